// Registry of the test module: a static table of the two test kernels.
#include "flaregen_kernel.h"

extern "C" {
void fgt_affine_f32_batch(const float* const* in, float* const* out, long n);
void fgt_affine_f32_scalar(const float* in, float* out);
void fgt_product_f64_batch(const double* const* in, double* const* out, long n);
void fgt_product_f64_scalar(const double* in, double* out);
}

namespace {

const char* const affine_inputs[] = {"x", "y"};
const char* const affine_outputs[] = {"u", "v"};
const int affine_terms[] = {2, 2};

const char* const product_inputs[] = {"a", "b", "c"};
const char* const product_outputs[] = {"p"};
const int product_terms[] = {2};
const int product_reflections[] = {3, 1};

const fg_kernel_info table[] = {
    {"affine_f32", "naive", "float32", 2, 2, affine_inputs, affine_outputs, affine_terms,
     0, nullptr, -1.0, 1, 2, 1,
     fgt_affine_f32_batch, nullptr, fgt_affine_f32_scalar, nullptr},
    {"product_f64", "horner", "float64", 3, 1, product_inputs, product_outputs, product_terms,
     2, product_reflections, 550.0, 0, 0, 1,
     nullptr, fgt_product_f64_batch, nullptr, fgt_product_f64_scalar},
};

}  // namespace

extern "C" const fg_kernel_info* fg_registry(int* count) {
    *count = static_cast<int>(sizeof(table) / sizeof(table[0]));
    return table;
}
