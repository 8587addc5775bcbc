// Test unit "affine_f32" (float32): out0 = 2 in0 + in1^2, out1 = in0 - in1.
#include "flaregen_kernel.h"

extern "C" void fgt_affine_f32_batch(const float*, const float* const* in, float* const* out,
                                     long n) {
    const float* a = in[0];
    const float* b = in[1];
    for (long r = 0; r < n; ++r) {
        out[0][r] = 2.0f * a[r] + b[r] * b[r];
        out[1][r] = a[r] - b[r];
    }
}

extern "C" void fgt_affine_f32_scalar(const float*, const float* in, float* out) {
    out[0] = 2.0f * in[0] + in[1] * in[1];
    out[1] = in[0] - in[1];
}
