// flaregen renderer: samples the entrance pupil, calls the generated kernels in ray packets,
// clips at the (polygonal) iris, and splats spectral energy into per-thread RGB images.
//
// The Python driver (flaregen/render/driver.py) prepares everything physical: the jobs (one
// per path and wavelength: kernel, Fresnel transmission, output columns), the emitters (one
// per point light or source-image pixel: direction, jitter footprint, sample count, spectrum)
// and the spectral-to-RGB weights. This file does the per-sample work:
//
//   1. pre-pass per (job, emitter group): evaluate the kernel on a coarse grid of entrance
//      positions, refine the cells near the sensor on a fine grid, and keep (dilated by one
//      cell) the fine cells from which a ray can land on the sensor and pass the stop;
//   2. per (job, emitter, chunk): draw positions uniformly over the kept cells with a 4-D
//      Kronecker (generalised golden ratio) sequence, Cranley-Patterson shifted per unit,
//      discard those outside the entrance disc, jitter directions over the emitter's
//      footprint, evaluate in packets, mask (sensor bounds, iris at every stop crossing,
//      finite outputs) without branches, weight by the Lambert cosine, splat bilinearly.
//
// Weights keep the estimate unbiased: a sample carries (kept area / entrance disc area) /
// samples * cos(theta_in) * transmission * spectrum * rgb(lambda); only cells from which no ray
// can land are skipped. Work units are assigned to threads statically and summed in order, so
// a render is deterministic for a given seed and thread count.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <array>
#include <memory>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <exception>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "flaregen_kernel.h"

namespace flaregen_render {
namespace py = pybind11;

// ---- random numbers and the low-discrepancy sequence -----------------------------------
inline uint64_t splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

inline double hash_u01(uint64_t a, uint64_t b, uint64_t c) {
    uint64_t h = splitmix64(splitmix64(splitmix64(a) ^ b) ^ c);
    return double(h >> 11) * (1.0 / 9007199254740992.0);
}

// Kronecker sequence x_n = frac(shift + n * alpha) with alpha_i = 1 / phi^i, phi the root of
// x^5 = x + 1 (Roberts' generalised golden ratio for four dimensions).
struct Kronecker4 {
    double alpha[4];
    double shift[4];
    Kronecker4(uint64_t seed, uint64_t unit) {
        const double phi = 1.1673039782614187;
        double p = 1.0;
        for (int i = 0; i < 4; ++i) {
            p /= phi;
            alpha[i] = p;
            shift[i] = hash_u01(seed, unit, uint64_t(i));
        }
    }
    void point(long n, double* out) const {
        for (int i = 0; i < 4; ++i) {
            double v = shift[i] + double(n) * alpha[i];
            out[i] = v - std::floor(v);
        }
    }
};

// ---- inputs from Python -----------------------------------------------------------------
struct Config {
    int width = 0, height = 0;
    double pixel_mm = 0.0, half_w = 0.0, half_h = 0.0;
    int blades = 0;
    double iris_rotation = 0.0;
    double stop_radius = 0.0;
    bool has_stop = false;
    double entrance_radius = 0.0;
    int coarse = 32, fine = 8;
    double coarse_margin_mm = 0.0, fine_margin_mm = 0.0;
    bool restrict_pupil = true;
    bool lambert = true;
    uint64_t seed = 0;
    int threads = 1;
    long packet = 256;
    long chunk = 32768;
};

struct Job {
    int kernel = -1;           // registry index; -1: the Python (exact) evaluator
    int n_inputs = 4;          // 5 when lambda is the kernel's fifth input
    double wavelength_nm = 550.0;
    int lambda_index = 0;
    double transmission = 1.0;
    int out_x = 0, out_y = 1, out_dx = 2, out_dy = 3;
    std::vector<int> stop_cols;  // pairs (x, y) of output columns, one per stop crossing
    int n_outputs = 4;
    int path_id = 0;           // the Python side's path index (for statistics)
};

struct Emitter {
    double dx, dy, jx, jy, cos_in;
    int group;
    long samples;
};

struct Probe {
    double dx, dy;
};

// ---- evaluators -----------------------------------------------------------------------
// Evaluates a packet: in[i][r] -> out[k][r] (float32 rows). One instance per thread.
class Evaluator {
public:
    virtual ~Evaluator() = default;
    virtual void eval(float* const* in, float* const* out, long n) = 0;
};

class KernelEvaluator : public Evaluator {
public:
    explicit KernelEvaluator(const fg_kernel_info* k) : k_(k) {}
    void eval(float* const* in, float* const* out, long n) override {
        if (k_->batch_f32) {
            k_->batch_f32(in, out, n);
            return;
        }
        in64_.resize(size_t(k_->n_inputs) * n);
        out64_.resize(size_t(k_->n_outputs) * n);
        std::vector<const double*> ip(k_->n_inputs);
        std::vector<double*> op(k_->n_outputs);
        for (int i = 0; i < k_->n_inputs; ++i) {
            ip[i] = in64_.data() + size_t(i) * n;
            for (long r = 0; r < n; ++r) in64_[size_t(i) * n + r] = in[i][r];
        }
        for (int o = 0; o < k_->n_outputs; ++o) op[o] = out64_.data() + size_t(o) * n;
        k_->batch_f64(ip.data(), op.data(), n);
        for (int o = 0; o < k_->n_outputs; ++o)
            for (long r = 0; r < n; ++r) out[o][r] = float(op[o][r]);
    }

private:
    const fg_kernel_info* k_;
    std::vector<double> in64_, out64_;
};

// Calls a Python function f(inputs (n_in, n) float64, path_id, wavelength_nm) -> (n_out, n)
// float64, NaN marking rays that fail (used for the exact-tracer mode).
class PythonEvaluator : public Evaluator {
public:
    PythonEvaluator(py::function fn, const Job& job) : fn_(std::move(fn)), job_(job) {}
    void eval(float* const* in, float* const* out, long n) override {
        py::gil_scoped_acquire gil;
        py::array_t<double> a({long(job_.n_inputs), n});
        auto av = a.mutable_unchecked<2>();
        for (int i = 0; i < job_.n_inputs; ++i)
            for (long r = 0; r < n; ++r) av(i, r) = in[i][r];
        py::array_t<double> res = fn_(a, job_.path_id, job_.wavelength_nm);
        auto rv = res.unchecked<2>();
        if (rv.shape(0) != job_.n_outputs || rv.shape(1) != n)
            throw std::runtime_error("exact evaluator returned the wrong shape");
        for (int o = 0; o < job_.n_outputs; ++o)
            for (long r = 0; r < n; ++r) out[o][r] = float(rv(o, r));
    }

private:
    py::function fn_;
    Job job_;
};

// ---- per-thread state ------------------------------------------------------------------
struct Packet {
    std::vector<float> in_data, out_data;
    std::vector<float*> in, out;
    std::vector<float> weight;
    void resize(int n_in, int n_out, long n) {
        in_data.assign(size_t(n_in) * n, 0.0f);
        out_data.assign(size_t(n_out) * n, 0.0f);
        in.resize(n_in);
        out.resize(n_out);
        for (int i = 0; i < n_in; ++i) in[i] = in_data.data() + size_t(i) * n;
        for (int o = 0; o < n_out; ++o) out[o] = out_data.data() + size_t(o) * n;
        weight.assign(n, 0.0f);
    }
};

struct ThreadState {
    std::vector<double> image;
    std::vector<long> evaluated, landed, prepass;
    double kernel_ns = 0.0;
};

inline double now_ns() {
    return std::chrono::duration<double, std::nano>(
               std::chrono::steady_clock::now().time_since_epoch()).count();
}

// ---- the renderer -----------------------------------------------------------------------
class Renderer {
public:
    Renderer(Config cfg, std::vector<Job> jobs, std::vector<Emitter> emitters,
             std::vector<Probe> probes, std::vector<int> probe_group, std::vector<double> spectra,
             int n_lambda, std::vector<double> rgb, py::object exact)
        : cfg_(cfg), jobs_(std::move(jobs)), emitters_(std::move(emitters)),
          probes_(std::move(probes)), probe_group_(std::move(probe_group)),
          spectra_(std::move(spectra)), n_lambda_(n_lambda), rgb_(std::move(rgb)),
          exact_(std::move(exact)) {
        int g = 0;
        for (const auto& e : emitters_) g = std::max(g, e.group + 1);
        n_groups_ = g;
        const double pi = 3.14159265358979323846;
        if (cfg_.blades >= 3) {
            for (int k = 0; k < cfg_.blades; ++k) {
                double phi = cfg_.iris_rotation + (2.0 * k + 1.0) * pi / cfg_.blades;
                normals_.push_back({std::cos(phi), std::sin(phi)});
            }
            apothem_ = std::cos(pi / cfg_.blades);
        }
        int count = 0;
        registry_ = fg_registry(&count);
        registry_count_ = count;
        for (const auto& j : jobs_)
            if (j.kernel >= count) throw std::out_of_range("job names a kernel outside the registry");
    }

    py::tuple run(py::object progress) {
        const int threads = std::max(1, cfg_.threads);
        std::vector<ThreadState> states(threads);
        for (auto& s : states) {
            s.image.assign(size_t(cfg_.width) * cfg_.height * 3, 0.0);
            s.evaluated.assign(jobs_.size(), 0);
            s.landed.assign(jobs_.size(), 0);
            s.prepass.assign(jobs_.size(), 0);
        }
        masks_.assign(jobs_.size() * size_t(n_groups_), {});
        // units: first every (job, group) pre-pass, then every (job, emitter, chunk)
        std::vector<std::array<long, 3>> units;
        for (size_t j = 0; j < jobs_.size(); ++j)
            for (size_t e = 0; e < emitters_.size(); ++e)
                for (long s = 0; s < emitters_[e].samples; s += cfg_.chunk)
                    units.push_back({long(j), long(e), s});
        const long n_pre = long(jobs_.size()) * n_groups_;
        const long total = n_pre + long(units.size());
        std::atomic<long> done{0};
        std::atomic<bool> failed{false};
        std::exception_ptr error;
        std::mutex error_lock;
        auto guarded = [&](auto&& body) {
            try {
                body();
            } catch (...) {
                std::lock_guard<std::mutex> lock(error_lock);
                if (!error) error = std::current_exception();
                failed = true;
            }
        };
        auto run_phase = [&](long count, auto&& work) {
            std::vector<std::thread> pool;
            std::atomic<int> running{threads};
            for (int t = 0; t < threads; ++t)
                pool.emplace_back([&, t]() {
                    guarded([&]() {
                        for (long u = t; u < count && !failed; u += threads) {
                            work(states[t], u);
                            ++done;
                        }
                    });
                    --running;
                });
            while (running.load() > 0) {  // report progress while the workers run
                std::this_thread::sleep_for(std::chrono::milliseconds(100));
                if (!progress.is_none() && !failed) {
                    py::gil_scoped_acquire gil;
                    guarded([&]() { progress(done.load(), total); });
                }
            }
            for (auto& th : pool) th.join();
        };
        {
            py::gil_scoped_release release;
            run_phase(n_pre, [&](ThreadState& st, long u) { prepass(st, u); });
            if (!failed)
                run_phase(long(units.size()), [&](ThreadState& st, long u) {
                    render_unit(st, units[u][0], units[u][1], units[u][2]);
                });
        }
        if (error) std::rethrow_exception(error);
        // sum the thread images in a fixed order
        py::array_t<float> image({long(cfg_.height), long(cfg_.width), 3L});
        float* img = image.mutable_data();
        const size_t n_px = size_t(cfg_.width) * cfg_.height * 3;
        for (size_t i = 0; i < n_px; ++i) {
            double v = 0.0;
            for (const auto& s : states) v += s.image[i];
            img[i] = float(v);
        }
        py::dict stats;
        std::vector<long> evaluated(jobs_.size(), 0), landed(jobs_.size(), 0),
            pre(jobs_.size(), 0), cells(jobs_.size(), 0);
        double kernel_ns = 0.0;
        for (const auto& s : states) {
            for (size_t j = 0; j < jobs_.size(); ++j) {
                evaluated[j] += s.evaluated[j];
                landed[j] += s.landed[j];
                pre[j] += s.prepass[j];
            }
            kernel_ns += s.kernel_ns;
        }
        for (size_t j = 0; j < jobs_.size(); ++j)
            for (int g = 0; g < n_groups_; ++g) cells[j] += long(mask(j, g).cells.size() / 2);
        stats["evaluated"] = evaluated;
        stats["landed"] = landed;
        stats["prepass"] = pre;
        stats["active_cells"] = cells;
        stats["fine_cells"] = long(cfg_.coarse) * cfg_.fine * cfg_.coarse * cfg_.fine;
        stats["kernel_seconds"] = kernel_ns * 1e-9;
        stats["threads"] = threads;
        return py::make_tuple(image, stats);
    }

private:
    struct Mask {
        std::vector<int> cells;  // (ix, iy) pairs of kept fine cells
        double cell = 0.0;       // fine cell size (mm)
    };

    Mask& mask(size_t job, int group) { return masks_[job * size_t(n_groups_) + group]; }

    std::unique_ptr<Evaluator> evaluator(const Job& job) {
        if (job.kernel < 0) return std::make_unique<PythonEvaluator>(exact_, job);
        return std::make_unique<KernelEvaluator>(&registry_[job.kernel]);
    }

    // Branch-free acceptance of one evaluated ray; returns its weight factor (0 if rejected).
    inline float accept(const Job& job, float* const* out, long r, float ex, float ey,
                        double margin_mm, double stop_slack) const {
        const float x = out[job.out_x][r], y = out[job.out_y][r];
        float ok = (std::fabs(x) <= float(cfg_.half_w + margin_mm)) &
                   (std::fabs(y) <= float(cfg_.half_h + margin_mm));
        const float r_stop = float(cfg_.stop_radius * stop_slack);
        auto iris = [&](float sx, float sy) -> float {
            if (cfg_.blades >= 3 && stop_slack <= 1.0) {
                float in = 1.0f;
                for (const auto& n : normals_)
                    in *= float(float(n[0]) * sx + float(n[1]) * sy <= r_stop * float(apothem_));
                return in;
            }
            return float(sx * sx + sy * sy <= r_stop * r_stop);
        };
        if (cfg_.has_stop) {
            for (size_t c = 0; c + 1 < job.stop_cols.size(); c += 2)
                ok *= iris(out[job.stop_cols[c]][r], out[job.stop_cols[c + 1]][r]);
        } else if (cfg_.blades >= 3) {
            ok *= iris(ex, ey);  // no stop: the iris shapes the entrance disc
        }
        ok *= float(std::isfinite(x) && std::isfinite(y));
        return ok;
    }

    void prepass(ThreadState& st, long unit) {
        const size_t j = size_t(unit / n_groups_);
        const int g = int(unit % n_groups_);
        const Job& job = jobs_[j];
        Mask& m = mask(j, g);
        const int G0 = cfg_.coarse, G1 = cfg_.fine, G = G0 * G1;
        const double R = cfg_.entrance_radius;
        m.cell = 2.0 * R / G;
        std::vector<Probe> probes;
        for (size_t p = 0; p < probes_.size(); ++p)
            if (probe_group_[p] == g) probes.push_back(probes_[p]);
        if (!cfg_.restrict_pupil || probes.empty()) {
            for (int iy = 0; iy < G; ++iy)
                for (int ix = 0; ix < G; ++ix) m.cells.insert(m.cells.end(), {ix, iy});
            return;
        }
        auto ev = evaluator(job);
        Packet pk;
        // coarse corners
        const int nc = G0 + 1;
        std::vector<char> near(size_t(nc) * nc, 0);
        auto corner_pass = [&](const std::vector<std::array<double, 2>>& pts, double margin,
                               double slack, std::vector<char>& flag) {
            const long n = long(pts.size());
            for (const auto& pr : probes) {
                for (long s = 0; s < n; s += cfg_.packet) {
                    long cnt = std::min(cfg_.packet, n - s);
                    pk.resize(job.n_inputs, job.n_outputs, cnt);
                    for (long r = 0; r < cnt; ++r) {
                        pk.in[0][r] = float(pts[s + r][0]);
                        pk.in[1][r] = float(pts[s + r][1]);
                        pk.in[2][r] = float(pr.dx);
                        pk.in[3][r] = float(pr.dy);
                        if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
                    }
                    double t0 = now_ns();
                    ev->eval(pk.in.data(), pk.out.data(), cnt);
                    st.kernel_ns += now_ns() - t0;
                    st.prepass[j] += cnt;
                    for (long r = 0; r < cnt; ++r)
                        flag[s + r] |= accept(job, pk.out.data(), r, pk.in[0][r], pk.in[1][r],
                                              margin, slack) > 0.0f;
                }
            }
        };
        std::vector<std::array<double, 2>> pts;
        pts.reserve(size_t(nc) * nc);
        for (int iy = 0; iy < nc; ++iy)
            for (int ix = 0; ix < nc; ++ix) pts.push_back({-R + ix * (2.0 * R / G0),
                                                           -R + iy * (2.0 * R / G0)});
        corner_pass(pts, cfg_.coarse_margin_mm, 1.5, near);
        std::vector<char> candidate(size_t(G0) * G0, 0);
        for (int iy = 0; iy < G0; ++iy)
            for (int ix = 0; ix < G0; ++ix) {
                bool any = near[iy * nc + ix] | near[iy * nc + ix + 1] |
                           near[(iy + 1) * nc + ix] | near[(iy + 1) * nc + ix + 1];
                if (!any) continue;
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dx = -1; dx <= 1; ++dx) {
                        int x = ix + dx, y = iy + dy;
                        if (x >= 0 && y >= 0 && x < G0 && y < G0) candidate[y * G0 + x] = 1;
                    }
            }
        // fine corners inside candidate coarse cells
        std::vector<char> active(size_t(G) * G, 0);
        const int nf = G1 + 1;
        std::vector<char> fnear;
        for (int cy = 0; cy < G0; ++cy)
            for (int cx = 0; cx < G0; ++cx) {
                if (!candidate[cy * G0 + cx]) continue;
                pts.clear();
                for (int iy = 0; iy < nf; ++iy)
                    for (int ix = 0; ix < nf; ++ix)
                        pts.push_back({-R + (cx * G1 + ix) * m.cell, -R + (cy * G1 + iy) * m.cell});
                fnear.assign(pts.size(), 0);
                corner_pass(pts, cfg_.fine_margin_mm, 1.02, fnear);
                for (int iy = 0; iy < G1; ++iy)
                    for (int ix = 0; ix < G1; ++ix) {
                        bool any = fnear[iy * nf + ix] | fnear[iy * nf + ix + 1] |
                                   fnear[(iy + 1) * nf + ix] | fnear[(iy + 1) * nf + ix + 1];
                        if (any) active[size_t(cy * G1 + iy) * G + cx * G1 + ix] = 1;
                    }
            }
        // dilate by one fine cell, drop cells that miss the entrance disc
        for (int iy = 0; iy < G; ++iy)
            for (int ix = 0; ix < G; ++ix) {
                bool keep = false;
                for (int dy = -1; dy <= 1 && !keep; ++dy)
                    for (int dx = -1; dx <= 1 && !keep; ++dx) {
                        int x = ix + dx, y = iy + dy;
                        keep = x >= 0 && y >= 0 && x < G && y < G && active[size_t(y) * G + x];
                    }
                if (!keep) continue;
                double x0 = -R + ix * m.cell, y0 = -R + iy * m.cell;
                double nx = std::clamp(0.0, x0, x0 + m.cell), ny = std::clamp(0.0, y0, y0 + m.cell);
                if (nx * nx + ny * ny > R * R) continue;
                m.cells.insert(m.cells.end(), {ix, iy});
            }
    }

    void render_unit(ThreadState& st, long j, long e, long start) {
        const Job& job = jobs_[j];
        const Emitter& em = emitters_[e];
        const Mask& m = mask(size_t(j), em.group);
        const long cells = long(m.cells.size() / 2);
        if (cells == 0 || em.samples <= 0) return;
        const long end = std::min(em.samples, start + cfg_.chunk);
        const double R = cfg_.entrance_radius;
        const double pi = 3.14159265358979323846;
        const double area_fraction = double(cells) * m.cell * m.cell / (pi * R * R);
        const double spectrum = spectra_[size_t(e) * n_lambda_ + job.lambda_index];
        const double w0 = area_fraction / double(em.samples) * em.cos_in * job.transmission *
                          spectrum;
        if (w0 == 0.0) return;
        const double* rgb = &rgb_[size_t(job.lambda_index) * 3];
        Kronecker4 seq(cfg_.seed, uint64_t(j) * 1000003ull + uint64_t(e));
        auto ev = evaluator(job);
        Packet pk;
        pk.resize(job.n_inputs, job.n_outputs, cfg_.packet);
        double p[4];
        long n = start;
        while (n < end) {
            long cnt = 0;
            while (cnt < cfg_.packet && n < end) {
                seq.point(n++, p);
                double scaled = p[0] * double(cells);
                long c = std::min(cells - 1, long(scaled));
                double fx = scaled - double(c);
                double x = -R + (m.cells[2 * c] + fx) * m.cell;
                double y = -R + (m.cells[2 * c + 1] + p[1]) * m.cell;
                if (x * x + y * y > R * R) continue;
                pk.in[0][cnt] = float(x);
                pk.in[1][cnt] = float(y);
                pk.in[2][cnt] = float(em.dx + (2.0 * p[2] - 1.0) * em.jx);
                pk.in[3][cnt] = float(em.dy + (2.0 * p[3] - 1.0) * em.jy);
                if (job.n_inputs > 4) pk.in[4][cnt] = float(job.wavelength_nm);
                ++cnt;
            }
            if (cnt == 0) continue;
            double t0 = now_ns();
            ev->eval(pk.in.data(), pk.out.data(), cnt);
            st.kernel_ns += now_ns() - t0;
            st.evaluated[j] += cnt;
            long landed = 0;
            for (long r = 0; r < cnt; ++r) {
                float ok = accept(job, pk.out.data(), r, pk.in[0][r], pk.in[1][r], 0.0, 1.0);
                float dx = pk.out[job.out_dx][r], dy = pk.out[job.out_dy][r];
                float lam = cfg_.lambert ? std::sqrt(std::max(0.0f, 1.0f - dx * dx - dy * dy))
                                         : 1.0f;
                pk.weight[r] = ok * lam;
                landed += ok > 0.0f;
            }
            st.landed[j] += landed;
            splat(st, job, pk, cnt, w0, rgb);
        }
    }

    void splat(ThreadState& st, const Job& job, const Packet& pk, long cnt, double w0,
               const double* rgb) const {
        const double inv = 1.0 / cfg_.pixel_mm;
        const int W = cfg_.width, H = cfg_.height;
        for (long r = 0; r < cnt; ++r) {
            if (pk.weight[r] == 0.0f) continue;
            double fx = pk.out[job.out_x][r] * inv + 0.5 * W - 0.5;
            double fy = -pk.out[job.out_y][r] * inv + 0.5 * H - 0.5;
            double x0 = std::floor(fx), y0 = std::floor(fy);
            double ax = fx - x0, ay = fy - y0;
            int ix = int(x0), iy = int(y0);
            double w = w0 * pk.weight[r];
            const double wts[4] = {(1 - ax) * (1 - ay) * w, ax * (1 - ay) * w, (1 - ax) * ay * w,
                                   ax * ay * w};
            const int px[4] = {ix, ix + 1, ix, ix + 1}, py[4] = {iy, iy, iy + 1, iy + 1};
            for (int q = 0; q < 4; ++q) {
                if (px[q] < 0 || py[q] < 0 || px[q] >= W || py[q] >= H) continue;
                double* dst = &st.image[(size_t(py[q]) * W + px[q]) * 3];
                dst[0] += wts[q] * rgb[0];
                dst[1] += wts[q] * rgb[1];
                dst[2] += wts[q] * rgb[2];
            }
        }
    }

    Config cfg_;
    std::vector<Job> jobs_;
    std::vector<Emitter> emitters_;
    std::vector<Probe> probes_;
    std::vector<int> probe_group_;
    std::vector<double> spectra_;
    int n_lambda_;
    std::vector<double> rgb_;
    py::object exact_;
    int n_groups_ = 1;
    std::vector<std::array<double, 2>> normals_;
    double apothem_ = 1.0;
    const fg_kernel_info* registry_ = nullptr;
    int registry_count_ = 0;
    std::vector<Mask> masks_;
};

// ---- Python entry point -------------------------------------------------------------------
inline py::tuple render(py::dict config, py::list jobs, py::array_t<double> emitters,
                        py::array_t<long> samples, py::array_t<double> probes,
                        py::array_t<double> spectra, py::array_t<double> rgb, py::object exact,
                        py::object progress) {
    Config c;
    c.width = config["width"].cast<int>();
    c.height = config["height"].cast<int>();
    c.pixel_mm = config["pixel_mm"].cast<double>();
    c.half_w = config["half_w"].cast<double>();
    c.half_h = config["half_h"].cast<double>();
    c.blades = config["blades"].cast<int>();
    c.iris_rotation = config["iris_rotation"].cast<double>();
    c.stop_radius = config["stop_radius"].cast<double>();
    c.has_stop = config["has_stop"].cast<bool>();
    c.entrance_radius = config["entrance_radius"].cast<double>();
    c.coarse = config["coarse"].cast<int>();
    c.fine = config["fine"].cast<int>();
    c.coarse_margin_mm = config["coarse_margin_mm"].cast<double>();
    c.fine_margin_mm = config["fine_margin_mm"].cast<double>();
    c.restrict_pupil = config["restrict_pupil"].cast<bool>();
    c.lambert = config["lambert"].cast<bool>();
    c.seed = config["seed"].cast<uint64_t>();
    c.threads = config["threads"].cast<int>();
    c.packet = config["packet"].cast<long>();
    c.chunk = config["chunk"].cast<long>();
    if (c.width <= 0 || c.height <= 0 || c.pixel_mm <= 0 || c.packet <= 0 || c.chunk <= 0)
        throw std::invalid_argument("render: bad image or packet configuration");

    std::vector<Job> js;
    for (auto item : jobs) {
        py::dict d = item.cast<py::dict>();
        Job j;
        j.kernel = d["kernel"].cast<int>();
        j.n_inputs = d["n_inputs"].cast<int>();
        j.n_outputs = d["n_outputs"].cast<int>();
        j.wavelength_nm = d["wavelength_nm"].cast<double>();
        j.lambda_index = d["lambda_index"].cast<int>();
        j.transmission = d["transmission"].cast<double>();
        j.out_x = d["out_x"].cast<int>();
        j.out_y = d["out_y"].cast<int>();
        j.out_dx = d["out_dx"].cast<int>();
        j.out_dy = d["out_dy"].cast<int>();
        j.stop_cols = d["stop_cols"].cast<std::vector<int>>();
        j.path_id = d["path_id"].cast<int>();
        js.push_back(j);
    }
    auto ev = emitters.unchecked<2>();
    auto sv = samples.unchecked<1>();
    if (ev.shape(1) != 6 || sv.shape(0) != ev.shape(0))
        throw std::invalid_argument("render: emitters must be (E, 6) with E sample counts");
    std::vector<Emitter> es;
    for (long e = 0; e < ev.shape(0); ++e)
        es.push_back({ev(e, 0), ev(e, 1), ev(e, 2), ev(e, 3), ev(e, 4), int(ev(e, 5)), sv(e)});
    auto pv = probes.unchecked<2>();
    std::vector<Probe> ps;
    std::vector<int> pg;
    for (long p = 0; p < pv.shape(0); ++p) {
        ps.push_back({pv(p, 0), pv(p, 1)});
        pg.push_back(int(pv(p, 2)));
    }
    auto spv = spectra.unchecked<2>();
    const int n_lambda = int(spv.shape(1));
    if (spv.shape(0) != ev.shape(0)) throw std::invalid_argument("render: spectra must be (E, L)");
    std::vector<double> sp(spectra.data(), spectra.data() + spectra.size());
    auto rv = rgb.unchecked<2>();
    if (rv.shape(0) != n_lambda || rv.shape(1) != 3)
        throw std::invalid_argument("render: rgb weights must be (L, 3)");
    std::vector<double> rg(rgb.data(), rgb.data() + rgb.size());
    Renderer r(c, std::move(js), std::move(es), std::move(ps), std::move(pg), std::move(sp),
               n_lambda, std::move(rg), exact);
    return r.run(progress);
}

inline void bind(py::module_& m) {
    m.def("render", &render, py::arg("config"), py::arg("jobs"), py::arg("emitters"),
          py::arg("samples"), py::arg("probes"), py::arg("spectra"), py::arg("rgb"),
          py::arg("exact") = py::none(), py::arg("progress") = py::none(),
          "render jobs x emitters into an (H, W, 3) float32 image; returns (image, stats)");
}

}  // namespace flaregen_render
