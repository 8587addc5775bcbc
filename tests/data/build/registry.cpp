// Registry of the test module: a static table of two test units and their kernels.
#include "flaregen_kernel.h"

extern "C" {
void fgt_affine_f32_batch(const float* C, const float* const* in, float* const* out, long n);
void fgt_affine_f32_scalar(const float* C, const float* in, float* out);
void fgt_product_f64_batch(const double* C, const double* const* in, double* const* out,
                           long n);
void fgt_product_f64_scalar(const double* C, const double* in, double* out);
}

namespace {

const char* const affine_inputs[] = {"x", "y"};
const char* const affine_outputs[] = {"u", "v"};
const int affine_terms[] = {2, 2};
const float affine_coef[] = {2.0f};

const char* const product_inputs[] = {"a", "b", "c"};
const char* const product_outputs[] = {"p"};
const int product_terms[] = {2};
const int product_reflections[] = {3, 1};
const double product_coef[] = {0.0};

const fg_unit_info units[] = {
    {"fgt_affine_f32", "naive", "float32", 2, 2, 0, 1, affine_terms, 1, 2, 1,
     fgt_affine_f32_batch, nullptr, fgt_affine_f32_scalar, nullptr},
    {"fgt_product_f64", "horner", "float64", 3, 1, 0, 1, product_terms, 0, 0, 1,
     nullptr, fgt_product_f64_batch, nullptr, fgt_product_f64_scalar},
};

const fg_kernel_info table[] = {
    {"affine_f32", &units[0], affine_inputs, affine_outputs, 0, nullptr, -1.0, affine_coef,
     nullptr},
    {"product_f64", &units[1], product_inputs, product_outputs, 2, product_reflections, 550.0,
     nullptr, product_coef},
};

}  // namespace

extern "C" const fg_unit_info* fg_units(int* count) {
    *count = static_cast<int>(sizeof(units) / sizeof(units[0]));
    return units;
}

extern "C" const fg_kernel_info* fg_registry(int* count) {
    *count = static_cast<int>(sizeof(table) / sizeof(table[0]));
    return table;
}
