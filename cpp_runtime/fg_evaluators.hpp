// Packet evaluators for the renderer: a generated kernel, or a Python function (the exact
// tracer, for validation renders). One instance per thread; rows are float32 SoA.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <stdexcept>
#include <utility>
#include <vector>

#include "flaregen_kernel.h"

namespace flaregen_render {
namespace py = pybind11;

class Evaluator {
public:
    virtual ~Evaluator() = default;
    // in[i][r] -> out[k][r] for r < n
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

// f(inputs (n_in, n) float64, path_id, wavelength_nm) -> (n_out, n) float64 with NaN rows for
// rays that fail; takes the GIL for each packet.
class PythonEvaluator : public Evaluator {
public:
    PythonEvaluator(py::object fn, int n_in, int n_out, int path_id, double wavelength_nm)
        : fn_(std::move(fn)), n_in_(n_in), n_out_(n_out), path_(path_id), wl_(wavelength_nm) {}
    ~PythonEvaluator() override {
        py::gil_scoped_acquire gil;
        fn_ = py::object();
    }
    void eval(float* const* in, float* const* out, long n) override {
        py::gil_scoped_acquire gil;
        py::array_t<double> a({long(n_in_), n});
        auto av = a.mutable_unchecked<2>();
        for (int i = 0; i < n_in_; ++i)
            for (long r = 0; r < n; ++r) av(i, r) = in[i][r];
        py::array_t<double> res = fn_(a, path_, wl_);
        auto rv = res.unchecked<2>();
        if (rv.shape(0) != n_out_ || rv.shape(1) != n)
            throw std::runtime_error("the exact evaluator returned the wrong shape");
        for (int o = 0; o < n_out_; ++o)
            for (long r = 0; r < n; ++r) out[o][r] = float(rv(o, r));
    }

private:
    py::object fn_;
    int n_in_, n_out_, path_;
    double wl_;
};

}  // namespace flaregen_render
