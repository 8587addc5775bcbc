// Test unit "product_f64" (float64): out0 = in0 in1 + in2.
#include "flaregen_kernel.h"

extern "C" void fgt_product_f64_batch(const double*, const double* const* in, double* const* out,
                                      long n) {
    for (long r = 0; r < n; ++r) out[0][r] = in[0][r] * in[1][r] + in[2][r];
}

extern "C" void fgt_product_f64_scalar(const double*, const double* in, double* out) {
    out[0] = in[0] * in[1] + in[2];
}
