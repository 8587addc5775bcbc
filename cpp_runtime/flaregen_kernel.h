// flaregen kernel ABI: what a generated kernel translation unit exports and what the
// runtime (bindings, renderer, benchmark) calls. Plain C, so that kernel units compile
// without pybind11 or Python headers in well under a second each.
//
// A kernel evaluates one polynomial system. Batch entry points take structure-of-arrays
// data: in[i][r] is input i of ray r, out[k][r] output k of ray r, for r < n. Scalar entry
// points take one ray: in[i], out[k]. Exactly one precision is set per kernel (the other
// pair of pointers is null).
#ifndef FLAREGEN_KERNEL_H
#define FLAREGEN_KERNEL_H

#ifdef __cplusplus
extern "C" {
#endif

typedef void (*fg_batch_f32)(const float* const* in, float* const* out, long n);
typedef void (*fg_batch_f64)(const double* const* in, double* const* out, long n);
typedef void (*fg_scalar_f32)(const float* in, float* out);
typedef void (*fg_scalar_f64)(const double* in, double* out);

typedef struct fg_kernel_info {
    const char* name;               // unique within a module, a C identifier
    const char* form;               // "naive", "table", "shared" or "horner"
    const char* dtype;              // "float32" or "float64"
    int n_inputs;
    int n_outputs;
    const char* const* input_names;
    const char* const* output_names;
    const int* terms_per_output;    // n_outputs entries
    int n_reflections;              // 0 for the primary path or a system not from a lens
    const int* reflections;         // the ghost's surface indices
    double wavelength_nm;           // baked wavelength; negative when lambda is an input
    long muls;                      // cost model per ray: multiplications (not in FMAs)
    long adds;                      //   additions (not in FMAs)
    long fmas;                      //   fused or fusable multiply-adds
    fg_batch_f32 batch_f32;
    fg_batch_f64 batch_f64;
    fg_scalar_f32 scalar_f32;
    fg_scalar_f64 scalar_f64;
} fg_kernel_info;

// Implemented by the generated registry unit of a module.
const fg_kernel_info* fg_registry(int* count);

#ifdef __cplusplus
}
#endif

#endif  // FLAREGEN_KERNEL_H
