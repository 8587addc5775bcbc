// Packet evaluation for the renderer: rays in structure-of-arrays packets, evaluated by a
// generated kernel (or any other Evaluator, e.g. the bindings' exact tracer). Plain C++.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <vector>

#include "flaregen_kernel.h"

namespace flaregen_render {

inline double now_ns() {
    return std::chrono::duration<double, std::nano>(
               std::chrono::steady_clock::now().time_since_epoch()).count();
}

class Evaluator {
public:
    virtual ~Evaluator() = default;
    // in[i][r] -> out[k][r] for r < n; rays that fail give NaN outputs
    virtual void eval(float* const* in, float* const* out, long n) = 0;
};

// A registry kernel; float64 kernels get their packet converted.
class KernelEvaluator : public Evaluator {
public:
    explicit KernelEvaluator(const fg_kernel_info* k) : k_(k) {}
    void eval(float* const* in, float* const* out, long n) override {
        const fg_unit_info& u = *k_->unit;
        if (u.batch_f32) {
            fg_run_batch(*k_, in, out, n);
            return;
        }
        in64_.resize(size_t(u.n_inputs) * n);
        out64_.resize(size_t(u.n_outputs) * n);
        std::vector<const double*> ip(u.n_inputs);
        std::vector<double*> op(u.n_outputs);
        for (int i = 0; i < u.n_inputs; ++i) {
            double* row = in64_.data() + size_t(i) * n;
            for (long r = 0; r < n; ++r) row[r] = in[i][r];
            ip[i] = row;
        }
        for (int o = 0; o < u.n_outputs; ++o) op[o] = out64_.data() + size_t(o) * n;
        fg_run_batch(*k_, ip.data(), op.data(), n);
        for (int o = 0; o < u.n_outputs; ++o)
            for (long r = 0; r < n; ++r) out[o][r] = float(op[o][r]);
    }

private:
    const fg_kernel_info* k_;
    std::vector<double> in64_, out64_;
};

// Rays of one packet: inputs, outputs and per-ray weights (SoA).
struct Packet {
    std::vector<float> in_data, out_data, weight;
    std::vector<uint32_t> pass;  // 0/1 per ray (Aperture::pass_mask)
    std::vector<float*> in, out;
    long size = 0, capacity = 0;
    void reset(int n_in, int n_out, long cap) {
        capacity = cap;
        size = 0;
        in_data.assign(size_t(n_in) * cap, 0.0f);
        out_data.assign(size_t(n_out) * cap, 0.0f);
        weight.assign(cap, 0.0f);
        pass.assign(cap, 0u);
        in.resize(n_in);
        out.resize(n_out);
        for (int i = 0; i < n_in; ++i) in[i] = in_data.data() + size_t(i) * cap;
        for (int o = 0; o < n_out; ++o) out[o] = out_data.data() + size_t(o) * cap;
    }
};

}  // namespace flaregen_render
