// flaregen._core: the prebuilt renderer core (pip install builds it with CMake; see
// CMakeLists.txt). pybind11 bindings over kernel libraries (fg_library.hpp: the generated
// units and registry that flaregen compiles at run time and this core loads by path), the
// benchmark timers and the renderer. Nothing here depends on a lens.
//
// A KernelLibrary object holds its library open; every call goes through its own registry
// table, so several libraries are used side by side in one process.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "fg_library.hpp"
#include "fg_peak.hpp"
#include "flaregen_kernel.h"
#include "render.hpp"

namespace py = pybind11;

namespace {

using flaregen_render::KernelLibrary;
using flaregen_render::now_ns;

py::list registry(const KernelLibrary& lib) {
    py::list out;
    for (int i = 0; i < lib.count(); ++i) {
        const fg_kernel_info& k = lib.at(i);
        const fg_unit_info& u = *k.unit;
        py::dict d;
        d["name"] = k.name;
        d["unit"] = u.name;
        d["form"] = u.form;
        d["dtype"] = u.dtype;
        std::vector<std::string> ins(k.input_names, k.input_names + u.n_inputs);
        std::vector<std::string> outs(k.output_names, k.output_names + u.n_outputs);
        d["inputs"] = ins;
        d["outputs"] = outs;
        d["terms_per_output"] = std::vector<int>(u.terms_per_output,
                                                 u.terms_per_output + u.n_outputs);
        d["reflections"] = std::vector<int>(k.reflections, k.reflections + k.n_reflections);
        d["wavelength_nm"] = k.wavelength_nm;
        d["n_coefficients"] = u.n_coefficients;
        d["muls"] = u.muls;
        d["adds"] = u.adds;
        d["fmas"] = u.fmas;
        out.append(d);
    }
    return out;
}

int unit_count(const KernelLibrary& lib) { return lib.unit_count(); }

// A (rows, n) C-contiguous array of T, checked; returns row pointers. Inputs may be
// read-only; outputs must be writeable.
template <typename T>
std::vector<T*> rows_of(py::array& a, long rows, const char* what, long* n, bool write) {
    if (!py::isinstance<py::array_t<T>>(a) || a.ndim() != 2 || a.shape(0) != rows ||
        !(a.flags() & py::array::c_style))
        throw std::invalid_argument(std::string(what) + ": need a C-contiguous (" +
                                    std::to_string(rows) + ", N) array of the kernel's dtype");
    if (write && !a.writeable())
        throw std::invalid_argument(std::string(what) + ": the array is not writeable");
    if (*n >= 0 && a.shape(1) != *n)
        throw std::invalid_argument(std::string(what) + ": inputs and outputs differ in N");
    *n = a.shape(1);
    std::vector<T*> ptrs(rows);
    T* base = const_cast<T*>(static_cast<const T*>(a.data()));
    for (long r = 0; r < rows; ++r) ptrs[r] = base + r * (*n);
    return ptrs;
}

template <typename T>
void call_batch(const fg_kernel_info& k, const T* const* in, T* const* out, long n) {
    fg_run_batch(k, in, out, n);
}

template <typename T>
void call_scalar(const fg_kernel_info& k, const T* in, T* out) {
    fg_run_scalar(k, in, out);
}

// Run the batch kernel over n rays split into `threads` contiguous chunks.
template <typename T>
void run_batch(const fg_kernel_info& k, const std::vector<T*>& in, const std::vector<T*>& out,
               long n, int threads) {
    if (threads <= 1 || n < 4096) {
        call_batch<T>(k, in.data(), out.data(), n);
        return;
    }
    std::vector<std::thread> pool;
    long chunk = (n + threads - 1) / threads;
    chunk = (chunk + 63) / 64 * 64;
    for (int t = 0; t < threads; ++t) {
        long lo = t * chunk, hi = std::min(n, lo + chunk);
        if (lo >= hi) break;
        pool.emplace_back([&, lo, hi]() {
            std::vector<const T*> i2(in.size());
            std::vector<T*> o2(out.size());
            for (size_t r = 0; r < in.size(); ++r) i2[r] = in[r] + lo;
            for (size_t r = 0; r < out.size(); ++r) o2[r] = out[r] + lo;
            call_batch<T>(k, i2.data(), o2.data(), hi - lo);
        });
    }
    for (auto& th : pool) th.join();
}

template <typename T>
void evaluate_t(const fg_kernel_info& k, py::array& inputs, py::array& outputs, int threads) {
    long n = -1;
    auto in = rows_of<T>(inputs, k.unit->n_inputs, "inputs", &n, false);
    auto out = rows_of<T>(outputs, k.unit->n_outputs, "outputs", &n, true);
    py::gil_scoped_release release;
    run_batch<T>(k, in, out, n, threads);
}

void evaluate(const KernelLibrary& lib, int index, py::array inputs, py::array outputs,
              int threads) {
    const fg_kernel_info& k = lib.at(index);
    if (k.unit->batch_f32)
        evaluate_t<float>(k, inputs, outputs, threads);
    else
        evaluate_t<double>(k, inputs, outputs, threads);
}

// Per-ray calls on array-of-structures data: inputs (N, n_inputs), outputs (N, n_outputs).
template <typename T>
void evaluate_scalar_t(const fg_kernel_info& k, py::array& inputs, py::array& outputs) {
    if (!py::isinstance<py::array_t<T>>(inputs) || !py::isinstance<py::array_t<T>>(outputs) ||
        inputs.ndim() != 2 || outputs.ndim() != 2 || inputs.shape(1) != k.unit->n_inputs ||
        outputs.shape(1) != k.unit->n_outputs || inputs.shape(0) != outputs.shape(0) ||
        !(inputs.flags() & py::array::c_style) || !(outputs.flags() & py::array::c_style) ||
        !outputs.writeable())
        throw std::invalid_argument("evaluate_scalar: need C-contiguous (N, n_inputs) and "
                                    "(N, n_outputs) arrays of the kernel's dtype");
    const T* in = static_cast<const T*>(inputs.data());
    T* out = static_cast<T*>(outputs.mutable_data());
    long n = inputs.shape(0);
    py::gil_scoped_release release;
    for (long r = 0; r < n; ++r) call_scalar<T>(k, in + r * k.unit->n_inputs, out + r * k.unit->n_outputs);
}

void evaluate_scalar(const KernelLibrary& lib, int index, py::array inputs,
                     py::array outputs) {
    const fg_kernel_info& k = lib.at(index);
    if (k.unit->scalar_f32)
        evaluate_scalar_t<float>(k, inputs, outputs);
    else
        evaluate_scalar_t<double>(k, inputs, outputs);
}

// A reusable spinning barrier for the benchmark's timed runs (threads are created once).
class SpinBarrier {
public:
    explicit SpinBarrier(int count) : count_(count) {}
    void wait() {
        const int gen = generation_.load();
        if (arrived_.fetch_add(1) + 1 == count_) {
            arrived_ = 0;
            generation_.fetch_add(1);
        } else {
            while (generation_.load() == gen) std::this_thread::yield();
        }
    }

private:
    const int count_;
    std::atomic<int> arrived_{0};
    std::atomic<int> generation_{0};
};

// Nanoseconds per ray of `repeats` timed batch runs over n rays split into `threads` chunks
// (after one warm-up run); the threads are started once, outside the timed region.
template <typename T>
std::vector<double> timed_runs(const fg_kernel_info& k, const std::vector<T*>& in,
                               const std::vector<T*>& out, long n, int threads, int repeats) {
    std::vector<double> times(repeats, 0.0);
    threads = std::max(1, std::min<int>(threads, int(n / 64) + 1));
    const long chunk = ((n + threads - 1) / threads + 63) / 64 * 64;
    SpinBarrier barrier(threads);
    auto worker = [&](int t) {
        const long lo = std::min(n, t * chunk), hi = std::min(n, lo + chunk);
        std::vector<const T*> i2(in.size());
        std::vector<T*> o2(out.size());
        for (size_t r = 0; r < in.size(); ++r) i2[r] = in[r] + lo;
        for (size_t r = 0; r < out.size(); ++r) o2[r] = out[r] + lo;
        if (hi > lo) call_batch<T>(k, i2.data(), o2.data(), hi - lo);
        for (int rep = 0; rep < repeats; ++rep) {
            barrier.wait();
            const double t0 = now_ns();
            if (hi > lo) call_batch<T>(k, i2.data(), o2.data(), hi - lo);
            barrier.wait();
            if (t == 0) times[rep] = (now_ns() - t0) / double(n);
        }
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < threads; ++t) pool.emplace_back(worker, t);
    worker(0);
    for (auto& th : pool) th.join();
    return times;
}

std::vector<double> time_batch(const KernelLibrary& lib, int index, py::array inputs,
                               py::array outputs, int repeats, int threads) {
    const fg_kernel_info& k = lib.at(index);
    std::vector<double> times;
    auto body = [&](auto tag) {
        using T = decltype(tag);
        long n = -1;
        auto in = rows_of<T>(inputs, k.unit->n_inputs, "inputs", &n, false);
        auto out = rows_of<T>(outputs, k.unit->n_outputs, "outputs", &n, true);
        py::gil_scoped_release release;
        times = timed_runs<T>(k, in, out, n, threads, repeats);
    };
    if (k.unit->batch_f32) body(float{}); else body(double{});
    return times;
}

// Nanoseconds per ray of per-ray (scalar) calls over AoS data.
std::vector<double> time_scalar(const KernelLibrary& lib, int index, py::array inputs,
                                py::array outputs, int repeats) {
    std::vector<double> times;
    evaluate_scalar(lib, index, inputs, outputs);  // warm-up and argument check
    long n = inputs.shape(0);
    for (int r = 0; r < repeats; ++r) {
        double t0 = now_ns();
        evaluate_scalar(lib, index, inputs, outputs);
        times.push_back((now_ns() - t0) / double(n));
    }
    return times;
}

std::vector<double> fma_peak(int repeats, long iterations) {
    py::gil_scoped_release release;
    return flaregen_peak::fma_rates(repeats, iterations);
}

std::vector<double> core_clock(int repeats, long iterations) {
    py::gil_scoped_release release;
    return flaregen_peak::clock_rates(repeats, iterations);
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "flaregen's prebuilt core: kernel libraries, benchmark timers and the renderer";
    m.attr("ABI_VERSION") = FG_ABI_VERSION;
    m.attr("ABI_DIGEST") = FG_CORE_ABI_DIGEST;
    m.attr("SOURCE_DIGEST") = FG_CORE_SOURCE_DIGEST;
    auto& library_error = py::register_exception<flaregen_render::LibraryError>(
        m, "KernelLibraryError", PyExc_ImportError);
    py::register_exception<flaregen_render::AbiError>(m, "KernelAbiError", library_error.ptr());
    py::class_<KernelLibrary> lib(m, "KernelLibrary", py::dynamic_attr(),
                                  "a kernel library opened by path (no path: no kernels)");
    lib.def(py::init<>());
    lib.def(py::init([](const std::string& path) {
                return std::make_unique<KernelLibrary>(path, FG_CORE_ABI_DIGEST);
            }),
            py::arg("path"));
    lib.def_property_readonly("path", &KernelLibrary::path);
    lib.def("registry", &registry, "metadata of every kernel in this library");
    lib.def("unit_count", &unit_count, "number of compiled units (structures) in this library");
    lib.def("evaluate", &evaluate, py::arg("index"), py::arg("inputs"), py::arg("outputs"),
            py::arg("threads") = 1,
            "batch evaluation: inputs (n_inputs, N), outputs (n_outputs, N), in place");
    lib.def("evaluate_scalar", &evaluate_scalar, py::arg("index"), py::arg("inputs"),
            py::arg("outputs"), "per-ray calls: inputs (N, n_inputs), outputs (N, n_outputs)");
    lib.def("time_batch", &time_batch, py::arg("index"), py::arg("inputs"), py::arg("outputs"),
            py::arg("repeats"), py::arg("threads") = 1, "ns per ray of repeated batch runs");
    lib.def("time_scalar", &time_scalar, py::arg("index"), py::arg("inputs"),
            py::arg("outputs"), py::arg("repeats"), "ns per ray of repeated per-ray calls");
    lib.def_static("fma_peak", &fma_peak, py::arg("repeats") = 5,
                   py::arg("iterations") = 20000000,
                   "measured float32 FMA throughput of one core (G FMA/s) per repeat");
    lib.def_static("core_clock", &core_clock, py::arg("repeats") = 5,
                   py::arg("iterations") = 2000000,
                   "the core clock (GHz) per repeat, from a chain of dependent integer adds");
    lib.attr("peak_chains") = flaregen_peak::chains;
    lib.attr("peak_lanes") = flaregen_peak::lanes;
    flaregen_render::bind_module(m, lib);
}
