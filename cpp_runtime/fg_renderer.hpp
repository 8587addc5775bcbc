// flaregen renderer core: pupil pre-pass, stratified sampling, packets, iris, splatting.
//
// Work comes in two phases, each split into units that threads take statically (unit u goes
// to thread u % T, and thread images are summed in a fixed order, so a render is
// deterministic for a seed and a thread count):
//
//   1. pre-pass per (path, emitter group): evaluate the path's probe kernels (a few of its
//      wavelengths) at the corners of a coarse grid over the entrance disc's square, for each
//      probe direction of the group. A coarse cell whose corners all land on the sensor and
//      pass the stop is kept whole; a cell near the sensor is refined on a fine grid and its
//      fine cells with a landing corner are kept; the kept cells are dilated by one fine cell
//      and clipped to the disc. Rays from skipped cells cannot reach the sensor.
//   2. per (job, group, range of kept cells): each cell gets, per emitter of the group,
//      floor(N_e / K + u) samples (K kept cells, N_e the emitter's samples, u a hashed uniform),
//      stratified in the cell by a shifted 4-D Kronecker sequence that also jitters the
//      directions over the emitter's footprint; emitters with fewer samples than cells pick
//      cells by systematic sampling instead. A sample carries (cell area / disc area) / (N_e / K) * cos(theta_in)
//      * transmission * spectrum, which keeps the estimate unbiased. Samples of one cell land
//      close together on the sensor, so splatting stays in cache. Packets go to the kernel;
//      the pass mask (sensor bounds, iris at every stop crossing, the rims that vignette the
//      path, finite output) is computed without branches; the Lambert cosine weights; bilinear splats go into a padded float
//      image, one channel per RGB.
#pragma once

#include <pybind11/pybind11.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "fg_evaluators.hpp"
#include "fg_sampling.hpp"
#include "flaregen_kernel.h"

namespace flaregen_render {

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
    long cells_per_unit = 256;
};

struct Job {
    int kernel = -1;  // registry index; -1: the Python (exact) evaluator
    int n_inputs = 4, n_outputs = 4;
    double wavelength_nm = 550.0;
    int lambda_index = 0;
    double transmission = 1.0;
    int out_x = 0, out_y = 1, out_dx = 2, out_dy = 3;
    std::vector<int> stop_cols;  // (x, y) output columns per stop crossing
    std::vector<int> rim_cols;   // squared-radius output columns of vignetting rims
    std::vector<double> rim_r2;  // their squared semi-apertures
    int path_id = 0;
};

struct Emitter {
    double dx, dy, jx, jy, cos_in;
    int group;
    long samples;
};

struct Probe {
    double dx, dy;
    int group;
};

inline double now_ns() {
    return std::chrono::duration<double, std::nano>(
               std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Rays of one packet: inputs, outputs and per-ray weights (SoA).
struct Packet {
    std::vector<float> in_data, out_data, weight, pass;
    std::vector<float*> in, out;
    long size = 0, capacity = 0;
    void reset(int n_in, int n_out, long cap) {
        capacity = cap;
        size = 0;
        in_data.assign(size_t(n_in) * cap, 0.0f);
        out_data.assign(size_t(n_out) * cap, 0.0f);
        weight.assign(cap, 0.0f);
        pass.assign(cap, 0.0f);
        in.resize(n_in);
        out.resize(n_out);
        for (int i = 0; i < n_in; ++i) in[i] = in_data.data() + size_t(i) * cap;
        for (int o = 0; o < n_out; ++o) out[o] = out_data.data() + size_t(o) * cap;
    }
};

struct ThreadState {
    std::vector<float> image;  // (height + 2) x (width + 2) x 3, one pixel of padding
    std::vector<long> evaluated, landed, prepass;
    double kernel_ns = 0.0;
};

struct Mask {
    std::vector<int> cells;  // (ix, iy) pairs of kept fine cells
    double cell = 0.0;       // fine cell size (mm)
    long count() const { return long(cells.size() / 2); }
};

class Renderer {
public:
    Renderer(Config cfg, std::vector<Job> jobs, std::vector<std::vector<int>> probe_jobs,
             std::vector<Emitter> emitters, std::vector<Probe> probes,
             std::vector<double> spectra, int n_lambda, std::vector<double> rgb,
             py::object exact)
        : cfg_(cfg), jobs_(std::move(jobs)), probe_jobs_(std::move(probe_jobs)),
          emitters_(std::move(emitters)), probes_(std::move(probes)),
          spectra_(std::move(spectra)), n_lambda_(n_lambda), rgb_(std::move(rgb)),
          exact_(std::move(exact)) {
        for (const auto& e : emitters_) n_groups_ = std::max(n_groups_, e.group + 1);
        members_.resize(n_groups_);
        for (size_t e = 0; e < emitters_.size(); ++e) members_[emitters_[e].group].push_back(e);
        const double pi = 3.14159265358979323846;
        if (cfg_.blades >= 3) {
            for (int k = 0; k < cfg_.blades; ++k) {
                double phi = cfg_.iris_rotation + (2.0 * k + 1.0) * pi / cfg_.blades;
                normals_.push_back({float(std::cos(phi)), float(std::sin(phi))});
            }
            apothem_ = std::cos(pi / cfg_.blades);
        }
        int count = 0;
        registry_ = fg_registry(&count);
        for (const auto& j : jobs_) check_job(j, count);
        for (const auto& e : emitters_)
            if (e.group < 0) throw std::out_of_range("an emitter has a negative group");
        for (const auto& p : probes_)
            if (p.group < 0 || p.group >= n_groups_)
                throw std::out_of_range("a probe names an unknown emitter group");
        for (const auto& list : probe_jobs_)
            for (int j : list)
                if (j < 0 || size_t(j) >= jobs_.size()) throw std::out_of_range("bad probe job");
    }

    py::tuple run(py::object progress);

private:
    // A job must match its kernel: four or five inputs (x, y, dx, dy, lambda) and every output
    // column it names inside the kernel's outputs; the packet code relies on it.
    void check_job(const Job& j, int registry_count) const {
        if (j.kernel >= registry_count)
            throw std::out_of_range("a job names a kernel outside the registry");
        if (j.kernel >= 0 && (registry_[j.kernel].unit->n_inputs != j.n_inputs ||
                              registry_[j.kernel].unit->n_outputs != j.n_outputs))
            throw std::invalid_argument("a job's input/output counts differ from its kernel's");
        if (j.n_inputs < 4 || j.n_inputs > 5)
            throw std::invalid_argument("a render job needs 4 or 5 kernel inputs");
        std::vector<int> cols = {j.out_x, j.out_y, j.out_dx, j.out_dy};
        cols.insert(cols.end(), j.stop_cols.begin(), j.stop_cols.end());
        cols.insert(cols.end(), j.rim_cols.begin(), j.rim_cols.end());
        for (int c : cols)
            if (c < 0 || c >= j.n_outputs)
                throw std::out_of_range("a job names an output column outside its kernel's");
        if (j.stop_cols.size() % 2 || j.rim_cols.size() != j.rim_r2.size())
            throw std::invalid_argument("a job's stop or rim columns do not pair up");
        if (j.path_id < 0 || size_t(j.path_id) >= probe_jobs_.size())
            throw std::out_of_range("a job names an unknown path");
    }

    Mask& kept(int path, int group) { return masks_[size_t(path) * n_groups_ + group]; }

    std::unique_ptr<Evaluator> evaluator(const Job& job) {
        if (job.kernel < 0) {
            py::gil_scoped_acquire gil;
            return std::make_unique<PythonEvaluator>(exact_, job.n_inputs, job.n_outputs,
                                                     job.path_id, job.wavelength_nm);
        }
        return std::make_unique<KernelEvaluator>(&registry_[job.kernel]);
    }

    // pass[r] = 1 for an evaluated ray that lands on the sensor (bounds widened by margin, in
    // mm), passes the iris at every stop crossing (the polygon only when slack is 1, else a
    // circle of the stop radius times slack) and every vignetting rim (radius times slack),
    // and has finite outputs; else 0. Branch-free loops over the packet.
    void pass_mask(const Job& job, const Packet& pk, double margin, double slack,
                   float* __restrict pass) const {
        const long n = pk.size;
        const float* __restrict ox = pk.out[job.out_x];
        const float* __restrict oy = pk.out[job.out_y];
        const float hw = float(cfg_.half_w + margin), hh = float(cfg_.half_h + margin);
        for (long r = 0; r < n; ++r)  // NaN fails both comparisons
            pass[r] = float(std::fabs(ox[r]) <= hw) * float(std::fabs(oy[r]) <= hh);
        const float rs = float(cfg_.stop_radius * slack), ap = float(rs * apothem_);
        const bool polygon = !normals_.empty() && slack == 1.0;
        auto iris = [&](const float* __restrict sx, const float* __restrict sy) {
            if (!polygon) {
                for (long r = 0; r < n; ++r) pass[r] *= float(sx[r] * sx[r] + sy[r] * sy[r] <= rs * rs);
                return;
            }
            for (const auto& nv : normals_) {
                const float a = nv[0], b = nv[1];
                for (long r = 0; r < n; ++r) pass[r] *= float(a * sx[r] + b * sy[r] <= ap);
            }
        };
        if (cfg_.has_stop) {
            for (size_t c = 0; c + 1 < job.stop_cols.size(); c += 2)
                iris(pk.out[job.stop_cols[c]], pk.out[job.stop_cols[c + 1]]);
        } else if (!normals_.empty()) {
            iris(pk.in[0], pk.in[1]);  // no stop: the iris shapes the entrance disc
        }
        for (size_t c = 0; c < job.rim_cols.size(); ++c) {
            const float* __restrict r2 = pk.out[job.rim_cols[c]];
            const float limit = float(job.rim_r2[c] * slack * slack);
            for (long r = 0; r < n; ++r) pass[r] *= float(r2[r] <= limit);
        }
    }

    void evaluate(ThreadState& st, Evaluator& ev, Packet& pk) {
        double t0 = now_ns();
        ev.eval(pk.in.data(), pk.out.data(), pk.size);
        st.kernel_ns += now_ns() - t0;
    }

    // The weight of one sample of an emitter that expects `expect` samples per kept cell:
    // (cell area / disc area) / expect * cos(theta_in) * transmission * spectrum.
    double sample_weight(const Job& job, size_t e_index, double cell_fraction,
                         double expect) const {
        const Emitter& e = emitters_[e_index];
        const double spectrum = spectra_[e_index * n_lambda_ + job.lambda_index];
        return cell_fraction / expect * e.cos_in * job.transmission * spectrum;
    }

    // Append a sample at entrance point (x, y), its direction jittered by q[2], q[3] in [0, 1)
    // over the emitter's footprint; the branch-free compaction keeps it only inside the disc.
    void push(Packet& pk, const Job& job, const Emitter& e, double x, double y, const double* q,
              float w) const {
        const long r = pk.size;
        pk.in[0][r] = float(x);
        pk.in[1][r] = float(y);
        pk.in[2][r] = float(e.dx + (2.0 * q[2] - 1.0) * e.jx);
        pk.in[3][r] = float(e.dy + (2.0 * q[3] - 1.0) * e.jy);
        if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
        pk.weight[r] = w;
        const double R = cfg_.entrance_radius;
        pk.size += long(x * x + y * y <= R * R);
    }

    void prepass(ThreadState& st, long unit);
    void corner_flags(ThreadState& st, int path, int group,
                      const std::vector<std::array<double, 2>>& pts, double margin,
                      double slack, std::vector<char>& any_pass,
                      std::vector<std::vector<char>>* per_eval);
    void render_unit(ThreadState& st, long job, int group, long c0, long c1);
    void render_sparse(ThreadState& st, long job, int group);
    void flush(ThreadState& st, const Job& job, Evaluator& ev, Packet& pk, long job_index,
               const double* rgb);

    Config cfg_;
    std::vector<Job> jobs_;
    std::vector<std::vector<int>> probe_jobs_;
    std::vector<Emitter> emitters_;
    std::vector<Probe> probes_;
    std::vector<double> spectra_;
    int n_lambda_;
    std::vector<double> rgb_;
    py::object exact_;
    int n_groups_ = 1;
    std::vector<std::vector<size_t>> members_;
    std::vector<std::array<float, 2>> normals_;
    double apothem_ = 1.0;
    const fg_kernel_info* registry_ = nullptr;
    std::vector<Mask> masks_;
};

inline void Renderer::corner_flags(ThreadState& st, int path, int group,
                                   const std::vector<std::array<double, 2>>& pts, double margin,
                                   double slack, std::vector<char>& any_pass,
                                   std::vector<std::vector<char>>* per_eval) {
    const long n = long(pts.size());
    any_pass.assign(pts.size(), 0);
    for (int j : probe_jobs_[path]) {
        const Job& job = jobs_[j];
        auto ev = evaluator(job);
        Packet pk;
        pk.reset(job.n_inputs, job.n_outputs, cfg_.packet);
        for (const Probe& pr : probes_) {
            if (pr.group != group) continue;
            std::vector<char> flags(pts.size(), 0);
            for (long s = 0; s < n; s += cfg_.packet) {
                pk.size = std::min(cfg_.packet, n - s);
                for (long r = 0; r < pk.size; ++r) {
                    pk.in[0][r] = float(pts[s + r][0]);
                    pk.in[1][r] = float(pts[s + r][1]);
                    pk.in[2][r] = float(pr.dx);
                    pk.in[3][r] = float(pr.dy);
                    if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
                }
                evaluate(st, *ev, pk);
                st.prepass[j] += pk.size;
                pass_mask(job, pk, margin, slack, pk.pass.data());
                for (long r = 0; r < pk.size; ++r) flags[s + r] = pk.pass[r] > 0.0f;
            }
            for (long i = 0; i < n; ++i) any_pass[i] |= flags[i];
            if (per_eval) per_eval->push_back(std::move(flags));
        }
    }
}

inline void Renderer::prepass(ThreadState& st, long unit) {
    const int path = int(unit / n_groups_), group = int(unit % n_groups_);
    Mask& m = kept(path, group);
    const int G0 = cfg_.coarse, G1 = cfg_.fine, G = G0 * G1;
    const double R = cfg_.entrance_radius;
    m.cell = 2.0 * R / G;
    std::vector<char> keep(size_t(G) * G, 0);
    if (!cfg_.restrict_pupil) {
        std::fill(keep.begin(), keep.end(), 1);
    } else {
        const int nc = G0 + 1;
        const double hc = 2.0 * R / G0;
        std::vector<std::array<double, 2>> pts;
        for (int iy = 0; iy < nc; ++iy)
            for (int ix = 0; ix < nc; ++ix) pts.push_back({-R + ix * hc, -R + iy * hc});
        std::vector<char> near, pass;
        std::vector<std::vector<char>> pass_each;
        corner_flags(st, path, group, pts, cfg_.coarse_margin_mm, 1.5, near, nullptr);
        corner_flags(st, path, group, pts, cfg_.fine_margin_mm, 1.02, pass, &pass_each);
        auto corner = [&](const std::vector<char>& f, int ix, int iy) {
            return f[iy * nc + ix] | f[iy * nc + ix + 1] | f[(iy + 1) * nc + ix] |
                   f[(iy + 1) * nc + ix + 1];
        };
        std::vector<char> full(size_t(G0) * G0, 0), refine(size_t(G0) * G0, 0);
        for (int iy = 0; iy < G0; ++iy)
            for (int ix = 0; ix < G0; ++ix) {
                for (const auto& f : pass_each)
                    full[iy * G0 + ix] |= f[iy * nc + ix] & f[iy * nc + ix + 1] &
                                          f[(iy + 1) * nc + ix] & f[(iy + 1) * nc + ix + 1];
                if (!corner(near, ix, iy)) continue;
                for (int dy = -1; dy <= 1; ++dy)
                    for (int dx = -1; dx <= 1; ++dx) {
                        int x = ix + dx, y = iy + dy;
                        if (x >= 0 && y >= 0 && x < G0 && y < G0) refine[y * G0 + x] = 1;
                    }
            }
        const int nf = G1 + 1;
        std::vector<char> fine_pass;
        for (int cy = 0; cy < G0; ++cy)
            for (int cx = 0; cx < G0; ++cx) {
                if (full[cy * G0 + cx]) {
                    for (int iy = 0; iy < G1; ++iy)
                        for (int ix = 0; ix < G1; ++ix)
                            keep[size_t(cy * G1 + iy) * G + cx * G1 + ix] = 1;
                    continue;
                }
                if (!refine[cy * G0 + cx]) continue;
                pts.clear();
                for (int iy = 0; iy < nf; ++iy)
                    for (int ix = 0; ix < nf; ++ix)
                        pts.push_back({-R + (cx * G1 + ix) * m.cell, -R + (cy * G1 + iy) * m.cell});
                corner_flags(st, path, group, pts, cfg_.fine_margin_mm, 1.02, fine_pass, nullptr);
                for (int iy = 0; iy < G1; ++iy)
                    for (int ix = 0; ix < G1; ++ix)
                        if (fine_pass[iy * nf + ix] | fine_pass[iy * nf + ix + 1] |
                            fine_pass[(iy + 1) * nf + ix] | fine_pass[(iy + 1) * nf + ix + 1])
                            keep[size_t(cy * G1 + iy) * G + cx * G1 + ix] = 1;
            }
    }
    // dilate by one fine cell and keep the cells that meet the entrance disc
    for (int iy = 0; iy < G; ++iy)
        for (int ix = 0; ix < G; ++ix) {
            bool any = false;
            for (int dy = -1; dy <= 1 && !any; ++dy)
                for (int dx = -1; dx <= 1 && !any; ++dx) {
                    int x = ix + dx, y = iy + dy;
                    any = x >= 0 && y >= 0 && x < G && y < G && keep[size_t(y) * G + x];
                }
            if (!any) continue;
            double x0 = -R + ix * m.cell, y0 = -R + iy * m.cell;
            double nx = std::clamp(0.0, x0, x0 + m.cell), ny = std::clamp(0.0, y0, y0 + m.cell);
            if (nx * nx + ny * ny <= R * R) m.cells.insert(m.cells.end(), {ix, iy});
        }
}

inline void Renderer::flush(ThreadState& st, const Job& job, Evaluator& ev, Packet& pk,
                            long j, const double* rgb) {
    if (pk.size == 0) return;
    evaluate(st, ev, pk);
    st.evaluated[j] += pk.size;
    const long n = pk.size;
    float* __restrict w = pk.weight.data();
    float* __restrict pass = pk.pass.data();
    const float* __restrict ox_ = pk.out[job.out_x];
    const float* __restrict oy_ = pk.out[job.out_y];
    const float* __restrict odx = pk.out[job.out_dx];
    const float* __restrict ody = pk.out[job.out_dy];
    pass_mask(job, pk, 0.0, 1.0, pass);
    if (cfg_.lambert)
        for (long r = 0; r < n; ++r)
            w[r] *= std::sqrt(std::max(0.0f, 1.0f - odx[r] * odx[r] - ody[r] * ody[r]));
    const float inv = float(1.0 / cfg_.pixel_mm);
    const int W = cfg_.width + 2;
    const float cx = 0.5f * cfg_.width + 0.5f, cy = 0.5f * cfg_.height + 0.5f;
    const float c0 = float(rgb[0]), c1 = float(rgb[1]), c2 = float(rgb[2]);
    float* __restrict img = st.image.data();
    long landed = 0;
    for (long r = 0; r < n; ++r) {
        if (pass[r] == 0.0f) continue;
        ++landed;
        const float wr = w[r];
        // accepted rays lie on the sensor, so pixels (ix, iy) .. (ix + 1, iy + 1) fall inside
        // the one-pixel padding: no bounds test
        const float fx = ox_[r] * inv + cx;
        const float fy = -oy_[r] * inv + cy;
        const int ix = int(fx), iy = int(fy);
        const float ax = fx - float(ix), ay = fy - float(iy);
        const float w0 = (1 - ay) * wr, w1 = ay * wr;
        const float w00 = (1 - ax) * w0, w10 = ax * w0, w01 = (1 - ax) * w1, w11 = ax * w1;
        float* p0 = img + (size_t(iy) * W + ix) * 3;
        float* p1 = p0 + size_t(W) * 3;
        p0[0] += w00 * c0; p0[1] += w00 * c1; p0[2] += w00 * c2;
        p0[3] += w10 * c0; p0[4] += w10 * c1; p0[5] += w10 * c2;
        p1[0] += w01 * c0; p1[1] += w01 * c1; p1[2] += w01 * c2;
        p1[3] += w11 * c0; p1[4] += w11 * c1; p1[5] += w11 * c2;
    }
    st.landed[j] += landed;
    pk.size = 0;
}

inline void Renderer::render_unit(ThreadState& st, long j, int group, long c0, long c1) {
    const Job& job = jobs_[j];
    const Mask& m = kept(job.path_id, group);
    const long K = m.count();
    if (K == 0) return;
    const double R = cfg_.entrance_radius;
    const double pi = 3.14159265358979323846;
    const double cell_fraction = m.cell * m.cell / (pi * R * R);
    const double* rgb = &rgb_[size_t(job.lambda_index) * 3];
    auto ev = evaluator(job);
    Packet pk;
    pk.reset(job.n_inputs, job.n_outputs, cfg_.packet);
    const auto& members = members_[group];
    std::vector<double> weight(members.size(), 0.0), expect(members.size());
    std::vector<size_t> dense;  // emitters with at least a sample per cell (the rest: sparse)
    for (size_t k = 0; k < members.size(); ++k) {
        expect[k] = double(emitters_[members[k]].samples) / double(K);
        if (expect[k] < 1.0) continue;
        weight[k] = sample_weight(job, members[k], cell_fraction, expect[k]);
        if (weight[k] != 0.0) dense.push_back(k);
    }
    if (dense.empty()) return;
    for (long c = c0; c < c1; ++c) {
        const double x0 = -R + m.cells[2 * c] * m.cell, y0 = -R + m.cells[2 * c + 1] * m.cell;
        for (size_t k : dense) {
            const size_t e_index = members[k];
            const Emitter& e = emitters_[e_index];
            const uint64_t stream = stream_key(uint64_t(j), uint64_t(e_index), uint64_t(c));
            const long n = long(std::floor(expect[k] + hash_u01(cfg_.seed, stream, 1)));
            const Kronecker4 seq = kronecker4(cfg_.seed, stream);
            const float fw = float(weight[k]);
            double p[4];
            for (long i = 0; i < n; ++i) {
                seq.at(i, p);
                push(pk, job, e, x0 + p[0] * m.cell, y0 + p[1] * m.cell, p, fw);
                if (pk.size == pk.capacity) flush(st, job, *ev, pk, j, rgb);
            }
        }
    }
    flush(st, job, *ev, pk, j, rgb);
}

// Emitters with fewer samples than kept cells: systematic sampling picks N of the K cells,
// cell floor((i + u) K / N) for sample i (each cell chosen with probability N / K, so the
// weights are those of the dense path), and the samples of all such emitters are visited in
// cell order (a counting sort), so that splats stay close together on the sensor.
inline void Renderer::render_sparse(ThreadState& st, long j, int group) {
    const Job& job = jobs_[j];
    const Mask& m = kept(job.path_id, group);
    const long K = m.count();
    if (K == 0) return;
    const double R = cfg_.entrance_radius;
    const double pi = 3.14159265358979323846;
    const double cell_fraction = m.cell * m.cell / (pi * R * R);
    const double* rgb = &rgb_[size_t(job.lambda_index) * 3];
    struct Pick {
        long cell;
        uint32_t member;
        uint32_t index;
    };
    const auto& members = members_[group];
    std::vector<Pick> picks;
    std::vector<Kronecker4> seqs(members.size());
    std::vector<float> weights(members.size(), 0.0f);
    for (size_t k = 0; k < members.size(); ++k) {
        const Emitter& e = emitters_[members[k]];
        const double expect = double(e.samples) / double(K);
        if (e.samples <= 0 || expect >= 1.0) continue;
        const uint64_t stream = stream_key(uint64_t(j), uint64_t(members[k]), ~0ull);
        seqs[k] = kronecker4(cfg_.seed, stream);
        weights[k] = float(sample_weight(job, members[k], cell_fraction, expect));
        const double offset = hash_u01(cfg_.seed, stream, 1), step = double(K) / e.samples;
        for (long i = 0; i < e.samples; ++i)
            picks.push_back({std::min(K - 1, long((double(i) + offset) * step)), uint32_t(k),
                             uint32_t(i)});
    }
    if (picks.empty()) return;
    std::vector<long> start(K + 1, 0);  // counting sort by cell
    for (const Pick& p : picks) ++start[p.cell + 1];
    for (long c = 0; c < K; ++c) start[c + 1] += start[c];
    std::vector<Pick> sorted(picks.size());
    for (const Pick& p : picks) sorted[start[p.cell]++] = p;
    auto ev = evaluator(job);
    Packet pk;
    pk.reset(job.n_inputs, job.n_outputs, cfg_.packet);
    double q[4];
    for (const Pick& p : sorted) {
        const Emitter& e = emitters_[members[p.member]];
        seqs[p.member].at(p.index, q);
        push(pk, job, e, -R + (m.cells[2 * p.cell] + q[0]) * m.cell,
             -R + (m.cells[2 * p.cell + 1] + q[1]) * m.cell, q, weights[p.member]);
        if (pk.size == pk.capacity) flush(st, job, *ev, pk, j, rgb);
    }
    flush(st, job, *ev, pk, j, rgb);
}

inline py::tuple Renderer::run(py::object progress) {
    const int threads = std::max(1, cfg_.threads);
    const size_t n_paths = probe_jobs_.size();
    std::vector<ThreadState> states(threads);
    const size_t padded = size_t(cfg_.width + 2) * (cfg_.height + 2) * 3;
    for (auto& s : states) {
        s.image.assign(padded, 0.0f);
        s.evaluated.assign(jobs_.size(), 0);
        s.landed.assign(jobs_.size(), 0);
        s.prepass.assign(jobs_.size(), 0);
    }
    masks_.assign(n_paths * size_t(n_groups_), {});
    const long n_pre = long(n_paths) * n_groups_;
    std::atomic<long> done{0};
    std::atomic<long> total{n_pre};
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
        int running = threads;
        std::mutex lock;
        std::condition_variable finished;
        for (int t = 0; t < threads; ++t)
            pool.emplace_back([&, t]() {
                guarded([&]() {
                    for (long u = t; u < count && !failed; u += threads) {
                        work(states[t], u);
                        ++done;
                    }
                });
                std::lock_guard<std::mutex> hold(lock);
                if (--running == 0) finished.notify_all();
            });
        // report progress every 100 ms until the workers are done (without waiting longer)
        std::unique_lock<std::mutex> hold(lock);
        while (!finished.wait_for(hold, std::chrono::milliseconds(100),
                                  [&] { return running == 0; })) {
            if (progress.is_none() || failed) continue;
            hold.unlock();
            {
                py::gil_scoped_acquire gil;
                guarded([&]() { progress(done.load(), total.load()); });
            }
            hold.lock();
        }
        hold.unlock();
        if (!progress.is_none() && !failed) {
            py::gil_scoped_acquire gil;
            guarded([&]() { progress(done.load(), total.load()); });
        }
        for (auto& th : pool) th.join();
    };
    std::vector<std::array<long, 4>> units;  // job, group, first cell, end cell
    {
        py::gil_scoped_release release;
        run_phase(n_pre, [&](ThreadState& st, long u) { prepass(st, u); });
        if (!failed) {
            for (size_t j = 0; j < jobs_.size(); ++j)
                for (int g = 0; g < n_groups_; ++g) {
                    long K = kept(jobs_[j].path_id, g).count();
                    for (long c = 0; c < K; c += cfg_.cells_per_unit)
                        units.push_back({long(j), g, c, std::min(K, c + cfg_.cells_per_unit)});
                    if (K > 0) units.push_back({long(j), g, -1, -1});  // the sparse emitters
                }
            total = n_pre + long(units.size());
            run_phase(long(units.size()), [&](ThreadState& st, long u) {
                if (units[u][2] < 0)
                    render_sparse(st, units[u][0], int(units[u][1]));
                else
                    render_unit(st, units[u][0], int(units[u][1]), units[u][2], units[u][3]);
            });
        }
    }
    if (error) std::rethrow_exception(error);
    py::array_t<float> image({long(cfg_.height), long(cfg_.width), 3L});
    float* img = image.mutable_data();
    const int W = cfg_.width + 2;
    for (int y = 0; y < cfg_.height; ++y)
        for (int x = 0; x < cfg_.width; ++x)
            for (int ch = 0; ch < 3; ++ch) {
                double v = 0.0;
                const size_t src = (size_t(y + 1) * W + (x + 1)) * 3 + ch;
                for (const auto& s : states) v += s.image[src];
                img[(size_t(y) * cfg_.width + x) * 3 + ch] = float(v);
            }
    std::vector<long> evaluated(jobs_.size(), 0), landed(jobs_.size(), 0), pre(jobs_.size(), 0);
    double kernel_ns = 0.0;
    for (const auto& s : states) {
        for (size_t j = 0; j < jobs_.size(); ++j) {
            evaluated[j] += s.evaluated[j];
            landed[j] += s.landed[j];
            pre[j] += s.prepass[j];
        }
        kernel_ns += s.kernel_ns;
    }
    std::vector<long> kept_cells;
    for (size_t p = 0; p < n_paths; ++p)
        for (int g = 0; g < n_groups_; ++g) kept_cells.push_back(kept(int(p), g).count());
    py::dict stats;
    stats["evaluated"] = evaluated;
    stats["landed"] = landed;
    stats["prepass"] = pre;
    stats["kept_cells"] = kept_cells;
    stats["fine_cells"] = long(cfg_.coarse) * cfg_.fine * cfg_.coarse * cfg_.fine;
    stats["kernel_seconds"] = kernel_ns * 1e-9;
    stats["threads"] = threads;
    return py::make_tuple(image, stats);
}

}  // namespace flaregen_render
