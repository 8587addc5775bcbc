// The splat method: Monte Carlo samples over the kept pupil cells, splatted bilinearly.
// Plain C++.
//
// Per (job, group, range of kept cells), each cell gets, per emitter of the group,
// floor(N_e / K + u) samples (K kept cells, N_e the emitter's samples, u a hashed uniform),
// stratified in the cell by a shifted 4-D Kronecker sequence that also jitters the direction
// over the emitter's footprint with a tent filter (neighbouring source pixels' footprints
// overlap, so an image source is reconstructed bilinearly, not in blocks). Emitters with
// fewer samples than cells pick cells by systematic sampling instead. A sample carries
// (cell area / disc area) / (N_e / K) * cos(theta_in) * transmission * spectrum, which keeps
// the estimate unbiased; the Lambert cosine of the arriving ray, the angle-dependent
// reflectance of a ghost's reflections and the iris texture weight it too.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "fg_context.hpp"
#include "fg_sampling.hpp"

namespace flaregen_render {

namespace detail {

// A tent-distributed offset in [-1, 1) from a uniform u in [0, 1).
inline double tent(double u) { return u < 0.5 ? std::sqrt(2.0 * u) - 1.0 : 1.0 - std::sqrt(2.0 - 2.0 * u); }

inline void push(const Plan& p, Packet& pk, const Job& job, const Emitter& e, double x, double y,
                 const double* q, float w) {
    const long r = pk.size;
    pk.in[0][r] = float(x);
    pk.in[1][r] = float(y);
    pk.in[2][r] = float(e.dx + 2.0 * tent(q[2]) * e.jx);
    pk.in[3][r] = float(e.dy + 2.0 * tent(q[3]) * e.jy);
    if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
    pk.weight[r] = w;
    const double R = p.domain_radius;
    pk.size += long(x * x + y * y <= R * R);
}

inline void flush(Context& cx, ThreadState& st, int j, Evaluator& ev, Packet& pk) {
    if (pk.size == 0) return;
    const Plan& p = cx.plan;
    const Job& job = p.jobs[j];
    cx.evaluate(st, ev, pk);
    JobCounters& count = st.counters[j];
    count.evaluated += pk.size;
    const long n = pk.size;
    float* __restrict w = pk.weight.data();
    uint32_t* __restrict pass = pk.pass.data();
    const float* __restrict ox = pk.out[job.out_x];
    const float* __restrict oy = pk.out[job.out_y];
    const float* __restrict odx = pk.out[job.out_dx];
    const float* __restrict ody = pk.out[job.out_dy];
    cx.aperture.pass_mask(job, pk, 0.0, 1.0, pass);
    cx.reflectance.apply(job, pk, w);
    cx.aperture.apply_texture(job, pk, w);
    if (p.lambert)
        for (long r = 0; r < n; ++r)
            w[r] *= std::sqrt(std::max(0.0f, 1.0f - odx[r] * odx[r] - ody[r] * ody[r]));
    const double inv = 1.0 / p.grid.pixel_mm;
    const double cxp = 0.5 * p.grid.width, cyp = 0.5 * p.grid.height;
    const double t0 = now_ns();
    RgbImage<double>& img = cx.image(st, job);
    const double* colour = cx.colour(job);
    for (long r = 0; r < n; ++r) {
        if (!pass[r]) continue;
        ++count.landed;
        img.splat(ox[r] * inv + cxp, -oy[r] * inv + cyp, w[r], colour, &count.outside);
    }
    st.accum_ns += now_ns() - t0;
    pk.size = 0;
}

}  // namespace detail

// Dense emitters (at least one sample per kept cell) over kept cells c0..c1.
inline void splat_cells(Context& cx, ThreadState& st, int j, int group, long c0, long c1) {
    const Plan& p = cx.plan;
    const Job& job = p.jobs[j];
    const Mask& m = cx.mask(job.path_id, group);
    const long K = m.count();
    if (K == 0) return;
    const double cell_fraction = m.cell * m.cell / p.aperture_area;
    auto ev = cx.make_evaluator(job);
    Packet pk;
    pk.reset(job.n_inputs, job.n_outputs, p.packet);
    const auto& members = cx.members[group];
    std::vector<double> weight(members.size(), 0.0), expect(members.size());
    std::vector<size_t> dense;
    for (size_t k = 0; k < members.size(); ++k) {
        expect[k] = double(p.emitters[members[k]].samples) / double(K);
        if (expect[k] < 1.0) continue;
        weight[k] = cell_fraction / expect[k] * cx.emitter_weight(job, members[k]);
        if (weight[k] != 0.0) dense.push_back(k);
    }
    if (dense.empty()) return;
    for (long c = c0; c < c1 && !cx.cancelled(); ++c) {
        const double x0 = m.x0 + m.cells[2 * c] * m.cell, y0 = m.y0 + m.cells[2 * c + 1] * m.cell;
        for (size_t k : dense) {
            const size_t e_index = members[k];
            const Emitter& e = p.emitters[e_index];
            const uint64_t stream = stream_key(uint64_t(j), uint64_t(e_index), uint64_t(c));
            const long n = long(std::floor(expect[k] + hash_u01(p.seed, stream, 1)));
            const Kronecker4 seq = kronecker4(p.seed, stream);
            const float fw = float(weight[k]);
            double q[4];
            for (long i = 0; i < n; ++i) {
                seq.at(i, q);
                detail::push(p, pk, job, e, x0 + q[0] * m.cell, y0 + q[1] * m.cell, q, fw);
                if (pk.size == pk.capacity) detail::flush(cx, st, j, *ev, pk);
            }
        }
    }
    detail::flush(cx, st, j, *ev, pk);
}

// Emitters with fewer samples than kept cells: systematic sampling picks N of the K cells,
// cell floor((i + u) K / N) for sample i (each cell chosen with probability N / K, so the
// weights are those of the dense path), visited in cell order (a counting sort), so that
// splats stay close together on the sensor.
inline void splat_sparse(Context& cx, ThreadState& st, int j, int group) {
    const Plan& p = cx.plan;
    const Job& job = p.jobs[j];
    const Mask& m = cx.mask(job.path_id, group);
    const long K = m.count();
    if (K == 0) return;
    const double cell_fraction = m.cell * m.cell / p.aperture_area;
    struct Pick {
        long cell;
        uint32_t member, index;
    };
    const auto& members = cx.members[group];
    std::vector<Pick> picks;
    std::vector<Kronecker4> seqs(members.size());
    std::vector<float> weights(members.size(), 0.0f);
    for (size_t k = 0; k < members.size(); ++k) {
        const Emitter& e = p.emitters[members[k]];
        const double expect = double(e.samples) / double(K);
        if (e.samples <= 0 || expect >= 1.0) continue;
        const uint64_t stream = stream_key(uint64_t(j), uint64_t(members[k]), ~0ull);
        seqs[k] = kronecker4(p.seed, stream);
        weights[k] = float(cell_fraction / expect * cx.emitter_weight(job, members[k]));
        const double offset = hash_u01(p.seed, stream, 1), step = double(K) / e.samples;
        for (long i = 0; i < e.samples; ++i)
            picks.push_back({std::min(K - 1, long((double(i) + offset) * step)), uint32_t(k),
                             uint32_t(i)});
    }
    if (picks.empty()) return;
    std::vector<long> start(K + 1, 0);
    for (const Pick& q : picks) ++start[q.cell + 1];
    for (long c = 0; c < K; ++c) start[c + 1] += start[c];
    std::vector<Pick> sorted(picks.size());
    for (const Pick& q : picks) sorted[start[q.cell]++] = q;
    auto ev = cx.make_evaluator(job);
    Packet pk;
    pk.reset(job.n_inputs, job.n_outputs, p.packet);
    double q[4];
    for (const Pick& s : sorted) {
        if (cx.cancelled()) break;
        const Emitter& e = p.emitters[members[s.member]];
        seqs[s.member].at(s.index, q);
        detail::push(p, pk, job, e, m.x0 + (m.cells[2 * s.cell] + q[0]) * m.cell,
                     m.y0 + (m.cells[2 * s.cell + 1] + q[1]) * m.cell, q, weights[s.member]);
        if (pk.size == pk.capacity) detail::flush(cx, st, j, *ev, pk);
    }
    detail::flush(cx, st, j, *ev, pk);
}

}  // namespace flaregen_render
