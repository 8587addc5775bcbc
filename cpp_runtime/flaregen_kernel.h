// flaregen kernel ABI: what generated translation units export and what the runtime
// (bindings, renderer, benchmark) calls. Plain C, so that kernel units compile without
// pybind11 or Python headers in well under a second each.
//
// Structure is code, coefficients are data. A *unit* is the compiled code of one exponent
// structure (which monomials each output has), form and dtype; it takes a pointer to a packed
// coefficient block. A *kernel* is a named system: a unit plus its coefficient block. Every
// kernel whose polynomials share a structure (the wavelengths of a path, paths of a lens,
// lenses) runs the same unit.
//
// Coefficient block of a unit with n inputs: when the unit normalises its inputs
// (`normalised` = 1), entries 0..n-1 are the input offsets and n..2n-1 the reciprocal input
// scales (u_i = (in_i - offset_i) * inv_scale_i); then the term coefficients in the order of
// the unit's code (`n_coefficients` entries in all, header included).
//
// Batch entry points take structure-of-arrays data: in[i][r] is input i of ray r, out[k][r]
// output k of ray r, for r < n. Scalar entry points take one ray: in[i], out[k]. Exactly one
// precision is set per unit (the other pair of pointers is null).
//
// Names in this table are generated identifiers ([A-Za-z_][A-Za-z0-9_]*, checked before code
// is printed); no text from a lens file reaches generated code.
#ifndef FLAREGEN_KERNEL_H
#define FLAREGEN_KERNEL_H

#ifdef __cplusplus
extern "C" {
#endif

typedef void (*fg_batch_f32)(const float* coef, const float* const* in, float* const* out,
                             long n);
typedef void (*fg_batch_f64)(const double* coef, const double* const* in, double* const* out,
                             long n);
typedef void (*fg_scalar_f32)(const float* coef, const float* in, float* out);
typedef void (*fg_scalar_f64)(const double* coef, const double* in, double* out);

typedef struct fg_unit_info {
    const char* name;               // u_<structure digest>
    const char* form;               // a lowering form, e.g. "horner"
    const char* dtype;              // "float32" or "float64"
    int n_inputs;
    int n_outputs;
    int normalised;                 // 1: the coefficient block starts with the normalisation
    long n_coefficients;            // size of the coefficient block
    const int* terms_per_output;    // n_outputs entries
    long muls;                      // cost model per ray: multiplications (not in FMAs)
    long adds;                      //   additions (not in FMAs)
    long fmas;                      //   fused or fusable multiply-adds
    fg_batch_f32 batch_f32;
    fg_batch_f64 batch_f64;
    fg_scalar_f32 scalar_f32;
    fg_scalar_f64 scalar_f64;
} fg_unit_info;

typedef struct fg_kernel_info {
    const char* name;               // unique within a module, a C identifier
    const fg_unit_info* unit;
    const char* const* input_names;  // n_inputs identifiers
    const char* const* output_names; // n_outputs identifiers
    int n_reflections;              // 0 for the primary path or a system not from a lens
    const int* reflections;         // the ghost's surface indices
    double wavelength_nm;           // baked wavelength; negative when lambda is an input
    const float* coef_f32;          // the coefficient block in the unit's dtype
    const double* coef_f64;
} fg_kernel_info;

// Implemented by the generated registry unit of a module.
const fg_unit_info* fg_units(int* count);
const fg_kernel_info* fg_registry(int* count);

#ifdef __cplusplus
}

// Run a kernel (its unit on its coefficients).
inline void fg_run_batch(const fg_kernel_info& k, const float* const* in, float* const* out,
                         long n) {
    k.unit->batch_f32(k.coef_f32, in, out, n);
}
inline void fg_run_batch(const fg_kernel_info& k, const double* const* in, double* const* out,
                         long n) {
    k.unit->batch_f64(k.coef_f64, in, out, n);
}
inline void fg_run_scalar(const fg_kernel_info& k, const float* in, float* out) {
    k.unit->scalar_f32(k.coef_f32, in, out);
}
inline void fg_run_scalar(const fg_kernel_info& k, const double* in, double* out) {
    k.unit->scalar_f64(k.coef_f64, in, out);
}
#endif

#endif  // FLAREGEN_KERNEL_H
