// The pupil pre-pass: which part of the domain disc (every ray that can enter the lens) can
// reach the sensor through the stop, per (path, emitter group). Plain C++.
//
// Two levels. A scan evaluates the path's probe kernels (a few of its wavelengths) at the
// corners of a grid over the whole domain square, for each probe direction of the group,
// and keeps the smallest square holding every scan cell with a corner that lands near the
// sensor and near the stop (the square where the group's rays can pass: off axis and
// stopped down, a few per cent of the domain). A coarse grid over that square follows: a
// coarse cell whose corners all land on the sensor and pass the stop is kept whole; a cell
// near the sensor is refined on a fine grid and its fine cells with a landing corner are
// kept; the kept cells are dilated by one fine cell and clipped to the disc. Rays from
// skipped cells cannot reach the sensor.
#pragma once

#include <algorithm>
#include <array>
#include <vector>

#include "fg_context.hpp"

namespace flaregen_render {

namespace detail {

// A landing test: sensor bounds widened by `margin` (mm), stop and rims widened by `slack`.
struct PassTest {
    double margin, slack;
};

// any[t][i] = some probe of the group through some probe job of the path passes test t from
// pts[i] (per_eval, if given, receives one flag vector of the last test per (job, probe));
// every point is evaluated once for all the tests.
inline void corner_flags(Context& cx, ThreadState& st, int path, int group,
                         const std::vector<std::array<double, 2>>& pts,
                         const std::vector<PassTest>& tests, std::vector<std::vector<char>>& any,
                         std::vector<std::vector<char>>* per_eval) {
    const Plan& p = cx.plan;
    const long n = long(pts.size());
    const size_t T = tests.size();
    any.assign(T, std::vector<char>(pts.size(), 0));
    for (int j : cx.probe_jobs[path]) {
        const Job& job = p.jobs[j];
        auto ev = cx.make_evaluator(job);
        Packet pk;  // no larger than the points: a call per refined cell must stay cheap
        pk.reset(job.n_inputs, job.n_outputs, std::min(p.packet, std::max(n, 1L)));
        for (const Probe& pr : p.probes) {
            if (pr.group != group) continue;
            std::vector<char> flags(pts.size(), 0);
            for (long s = 0; s < n; s += p.packet) {
                pk.size = std::min(p.packet, n - s);
                for (long r = 0; r < pk.size; ++r) {
                    pk.in[0][r] = float(pts[s + r][0]);
                    pk.in[1][r] = float(pts[s + r][1]);
                    pk.in[2][r] = float(pr.dx);
                    pk.in[3][r] = float(pr.dy);
                    if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
                }
                cx.evaluate(st, *ev, pk);
                st.counters[j].prepass += pk.size;
                for (size_t t = 0; t < T; ++t) {
                    cx.aperture.pass_mask(job, pk, tests[t].margin, tests[t].slack,
                                          pk.pass.data());
                    for (long r = 0; r < pk.size; ++r) {
                        const char f = pk.pass[r] > 0.0f;
                        any[t][s + r] |= f;
                        if (t + 1 == T) flags[s + r] = f;
                    }
                }
            }
            if (per_eval) per_eval->push_back(std::move(flags));
        }
    }
}

}  // namespace detail

namespace detail {

struct Square {
    double x0 = 0.0, y0 = 0.0, side = 0.0;  // side 0: nothing passes
};

// The square (inside the domain's) holding every scan cell with a corner that lands near the
// sensor and near the stop, dilated by one scan cell.
inline Square passing_square(Context& cx, ThreadState& st, int path, int group) {
    const Plan& p = cx.plan;
    const double R = p.domain_radius;
    const int S = p.prepass.scan, n = S + 1;
    const double h = 2.0 * R / S;
    std::vector<std::array<double, 2>> pts;
    for (int iy = 0; iy < n; ++iy)
        for (int ix = 0; ix < n; ++ix) pts.push_back({-R + ix * h, -R + iy * h});
    std::vector<std::vector<char>> flags;
    corner_flags(cx, st, path, group, pts, {{p.prepass.coarse_margin_mm, 1.5}}, flags, nullptr);
    const std::vector<char>& near = flags[0];
    int lo_x = S, lo_y = S, hi_x = -1, hi_y = -1;
    for (int iy = 0; iy < n; ++iy)
        for (int ix = 0; ix < n; ++ix) {
            if (!near[size_t(iy) * n + ix]) continue;
            lo_x = std::min(lo_x, ix - 2);  // the cells around the corner, and one more
            lo_y = std::min(lo_y, iy - 2);
            hi_x = std::max(hi_x, ix + 1);
            hi_y = std::max(hi_y, iy + 1);
        }
    if (hi_x < 0) return {};
    lo_x = std::max(lo_x, 0);
    lo_y = std::max(lo_y, 0);
    hi_x = std::min(hi_x, S - 1);
    hi_y = std::min(hi_y, S - 1);
    const int side = std::max(hi_x - lo_x, hi_y - lo_y) + 1;  // in scan cells
    const int x = std::min(lo_x, S - side), y = std::min(lo_y, S - side);
    return {-R + x * h, -R + y * h, side * h};
}

}  // namespace detail

inline void prepass(Context& cx, ThreadState& st, int path, int group) {
    const Plan& p = cx.plan;
    Mask& m = cx.mask(path, group);
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1;
    const double R = p.domain_radius;
    m.cells.clear();
    m.roots.clear();
    m.grid = G;
    std::vector<char> keep(size_t(G) * G, 0);
    const bool restricted = p.prepass.restrict_pupil && !cx.probe_jobs[path].empty();
    const detail::Square sq = restricted ? detail::passing_square(cx, st, path, group)
                                         : detail::Square{-R, -R, 2.0 * R};
    if (!(sq.side > 0.0)) return;
    m.x0 = sq.x0;
    m.y0 = sq.y0;
    m.cell = sq.side / G;
    if (!restricted) {
        std::fill(keep.begin(), keep.end(), 1);
    } else {
        const int nc = G0 + 1;
        const double hc = sq.side / G0;
        std::vector<std::array<double, 2>> pts;
        for (int iy = 0; iy < nc; ++iy)
            for (int ix = 0; ix < nc; ++ix) pts.push_back({m.x0 + ix * hc, m.y0 + iy * hc});
        std::vector<std::vector<char>> flags, pass_each;  // near the sensor; passing
        detail::corner_flags(cx, st, path, group, pts,
                             {{p.prepass.coarse_margin_mm, 1.5}, {p.prepass.fine_margin_mm, 1.02}},
                             flags, &pass_each);
        const std::vector<char>& near = flags[0];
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
                        const int x = ix + dx, y = iy + dy;
                        if (x >= 0 && y >= 0 && x < G0 && y < G0) refine[y * G0 + x] = 1;
                    }
            }
        // the fine grids of every refined coarse cell, evaluated in one batch, each point
        // once (neighbouring cells share their edges)
        const int nf = G1 + 1;
        std::vector<int> refined;  // coarse cell indices, in order
        std::vector<int> point_of(size_t(G + 1) * (G + 1), -1);  // lattice point -> pts index
        pts.clear();
        for (int cy = 0; cy < G0; ++cy)
            for (int cxi = 0; cxi < G0; ++cxi) {
                if (full[cy * G0 + cxi]) {
                    for (int iy = 0; iy < G1; ++iy)
                        for (int ix = 0; ix < G1; ++ix)
                            keep[size_t(cy * G1 + iy) * G + cxi * G1 + ix] = 1;
                    continue;
                }
                if (!refine[cy * G0 + cxi]) continue;
                refined.push_back(cy * G0 + cxi);
                for (int iy = 0; iy < nf; ++iy)
                    for (int ix = 0; ix < nf; ++ix) {
                        int& at = point_of[size_t(cy * G1 + iy) * (G + 1) + cxi * G1 + ix];
                        if (at >= 0) continue;
                        at = int(pts.size());
                        pts.push_back({m.x0 + (cxi * G1 + ix) * m.cell,
                                       m.y0 + (cy * G1 + iy) * m.cell});
                    }
            }
        std::vector<std::vector<char>> fine_flags(1);
        if (!refined.empty() && !cx.cancelled())
            detail::corner_flags(cx, st, path, group, pts, {{p.prepass.fine_margin_mm, 1.02}},
                                 fine_flags, nullptr);
        const std::vector<char>& fine_pass = fine_flags[0];
        auto fine = [&](int X, int Y) { return fine_pass[point_of[size_t(Y) * (G + 1) + X]]; };
        for (size_t r = 0; r < refined.size() && !cx.cancelled(); ++r) {
            const int cy = refined[r] / G0, cxi = refined[r] % G0;
            for (int iy = 0; iy < G1; ++iy)
                for (int ix = 0; ix < G1; ++ix) {
                    const int X = cxi * G1 + ix, Y = cy * G1 + iy;
                    if (fine(X, Y) | fine(X + 1, Y) | fine(X, Y + 1) | fine(X + 1, Y + 1))
                        keep[size_t(Y) * G + X] = 1;
                }
        }
    }
    // dilate by one fine cell and keep the cells that meet the domain disc
    for (int iy = 0; iy < G; ++iy)
        for (int ix = 0; ix < G; ++ix) {
            bool any = false;
            for (int dy = -1; dy <= 1 && !any; ++dy)
                for (int dx = -1; dx <= 1 && !any; ++dx) {
                    const int x = ix + dx, y = iy + dy;
                    any = x >= 0 && y >= 0 && x < G && y < G && keep[size_t(y) * G + x];
                }
            if (!any) continue;
            const double x0 = m.x0 + ix * m.cell, y0 = m.y0 + iy * m.cell;
            const double nx = std::clamp(0.0, x0, x0 + m.cell), ny = std::clamp(0.0, y0, y0 + m.cell);
            if (nx * nx + ny * ny <= R * R) m.cells.insert(m.cells.end(), {ix, iy});
        }
    // the coarse cells holding a kept cell, in the order of their first kept cell
    std::vector<char> seen(size_t(G0) * G0, 0);
    for (long c = 0; c < m.count(); ++c) {
        const int bx = m.cells[2 * c] / G1, by = m.cells[2 * c + 1] / G1;
        char& s = seen[size_t(by) * G0 + bx];
        if (!s) {
            s = 1;
            m.roots.insert(m.roots.end(), {bx, by});
        }
    }
}

}  // namespace flaregen_render
