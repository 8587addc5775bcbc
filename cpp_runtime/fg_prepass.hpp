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
//
// Pruning: both grids are evaluated only where a point can change the result. The scan runs
// first on every 4th line; a block of 4 x 4 scan cells is filled in only where it can widen
// the square and a point in it can land near. A refined coarse cell's fine grid is evaluated
// only if a fine point in it can pass. "Cannot" is a bound from the coarse points' values of
// each constraint (sensor sides, stop, rims; positive fails): the smallest corner value less
// twice the sampled curvature (the kernels are smooth; a bilinear interpolant is off by an
// eighth of it) and a quarter of the corner range must stay positive. `prepass.exhaustive`
// evaluates every point (the reference the pruned pass is tested against).
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "fg_context.hpp"

namespace flaregen_render {

namespace detail {

// A landing test: sensor bounds widened by `margin` (mm), stop and rims widened by `slack`.
struct PassTest {
    double margin, slack;
};

using Points = std::vector<std::array<double, 2>>;

// The path's probe kernels at some points, per "eval" (a probe job and a probe of the group).
struct Probed {
    std::vector<std::vector<char>> any;   // [test][point]: some eval passes the test
    std::vector<std::vector<char>> last;  // [eval][point]: passes the last test (if asked)
    // [eval][constraint][point]: the bound test's constraint values (if asked)
    std::vector<std::vector<std::vector<double>>> values;
};

// Constraint values of ray r for test t, dimensionless, positive fails: the sensor's four
// sides, |s|^2 at each iris point against (stop radius * slack)^2 (the circle holds the
// polygon) and each rim; pass_mask passes a ray only where all are <= 0.
inline void constraint_values(const Plan& p, const Job& job, const Packet& pk, long r,
                              const PassTest& t, double* c) {
    int k = 0;
    const double hw = float(p.grid.half_w() + t.margin), hh = float(p.grid.half_h() + t.margin);
    const double ox = pk.out[job.out_x][r], oy = pk.out[job.out_y][r];
    c[k++] = (ox - hw) / hw;
    c[k++] = (-ox - hw) / hw;
    c[k++] = (oy - hh) / hh;
    c[k++] = (-oy - hh) / hh;
    const double rs2 = p.iris.stop_radius * t.slack * p.iris.stop_radius * t.slack;
    auto iris = [&](double sx, double sy) { c[k++] = (sx * sx + sy * sy) / rs2 - 1.0; };
    if (p.iris.has_stop) {
        for (int s = 0; s < job.n_stops; ++s)
            iris(pk.out[job.stop_cols[2 * s]][r], pk.out[job.stop_cols[2 * s + 1]][r]);
    } else if (p.iris.blades >= 3) {
        iris(pk.in[0][r], pk.in[1][r]);
    }
    for (int m = 0; m < job.n_rims; ++m) {
        const double limit = job.rim_r2[m] * t.slack * t.slack;
        c[k++] = limit > 0.0 ? pk.out[job.rim_cols[m]][r] / limit - 1.0 : 0.0;
    }
}

inline int constraint_count(const Plan& p, const Job& job) {
    const int irises = p.iris.has_stop ? job.n_stops : (p.iris.blades >= 3 ? 1 : 0);
    return 4 + irises + job.n_rims;
}

// The probe kernels of `path` at pts, every point evaluated once for all the tests; with
// `last`, the per-eval flags of the last test; with `bound`, that test's constraint values.
inline Probed probe(Context& cx, ThreadState& st, int path, int group, const Points& pts,
                    const std::vector<PassTest>& tests, bool last, const PassTest* bound) {
    const Plan& p = cx.plan;
    const long n = long(pts.size());
    const size_t T = tests.size();
    Probed out;
    out.any.assign(T, std::vector<char>(pts.size(), 0));
    if (n == 0) return out;
    std::vector<double> c;
    for (int j : cx.probe_jobs[path]) {
        const Job& job = p.jobs[j];
        auto ev = cx.make_evaluator(job);
        Packet pk;  // no larger than the points: a call per refined cell must stay cheap
        pk.reset(job.n_inputs, job.n_outputs, std::min(p.packet, n));
        const int K = constraint_count(p, job);
        c.resize(K);
        for (const Probe& pr : p.probes) {
            if (pr.group != group) continue;
            std::vector<char> flags(last ? pts.size() : 0, 0);
            std::vector<std::vector<double>> values(bound ? K : 0, std::vector<double>(n));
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
                        out.any[t][s + r] |= f;
                        if (last && t + 1 == T) flags[s + r] = f;
                    }
                }
                if (bound)
                    for (long r = 0; r < pk.size; ++r) {
                        constraint_values(p, job, pk, r, *bound, c.data());
                        for (int k = 0; k < K; ++k) values[k][s + r] = c[k];
                    }
            }
            if (last) out.last.push_back(std::move(flags));
            if (bound) out.values.push_back(std::move(values));
        }
    }
    return out;
}

// A lower bound of a smooth f over cell (i, j) of an n x n lattice of its values (corners
// (i..i+1, j..j+1), row-major): the smallest corner value less twice the largest second
// differences along x and y at the corners and a quarter of the corner range. NaN where a
// value it uses is not finite.
inline double lower_bound(const std::vector<double>& f, int n, int i, int j) {
    auto at = [&](int x, int y) { return f[size_t(y) * n + x]; };
    double lo = at(i, j), hi = lo, dxx = 0.0, dyy = 0.0;
    for (int b = j; b <= j + 1; ++b)
        for (int a = i; a <= i + 1; ++a) {
            const double v = at(a, b);
            if (!std::isfinite(v)) return NAN;
            lo = std::min(lo, v);
            hi = std::max(hi, v);
            const int x = std::clamp(a, 1, n - 2), y = std::clamp(b, 1, n - 2);
            const double sx = at(x - 1, b) - 2.0 * at(x, b) + at(x + 1, b);
            const double sy = at(a, y - 1) - 2.0 * at(a, y) + at(a, y + 1);
            if (!std::isfinite(sx) || !std::isfinite(sy)) return NAN;
            dxx = std::max(dxx, std::fabs(sx));
            dyy = std::max(dyy, std::fabs(sy));
        }
    return lo - 2.0 * (dxx + dyy) - 0.25 * (hi - lo);
}

// Whether no point of cell (i, j) of the lattice passes the bound test for any eval: each
// eval fails some constraint everywhere on the cell (by more than float rounding).
inline bool cannot_pass(const Probed& pr, int n, int i, int j) {
    if (n < 3) return false;  // no second differences
    for (const auto& eval : pr.values) {
        bool fails = false;
        for (size_t k = 0; k < eval.size() && !fails; ++k) fails = lower_bound(eval[k], n, i, j) > 1e-4;
        if (!fails) return false;
    }
    return true;
}

struct Square {
    double x0 = 0.0, y0 = 0.0, side = 0.0;  // side 0: nothing passes
};

// Scan cells (lo_x..hi_x, lo_y..hi_y): the cells around the near corners, and one more.
struct ScanBox {
    int lo_x, lo_y, hi_x = -1, hi_y = -1;
    void add(int ix, int iy) {
        lo_x = std::min(lo_x, ix - 2);
        lo_y = std::min(lo_y, iy - 2);
        hi_x = std::max(hi_x, ix + 1);
        hi_y = std::max(hi_y, iy + 1);
    }
    // whether corners x0..x1, y0..y1 can widen it
    bool widens(int x0, int x1, int y0, int y1) const {
        return x0 - 2 < lo_x || y0 - 2 < lo_y || x1 + 1 > hi_x || y1 + 1 > hi_y;
    }
};

// The square (inside the domain's) holding every scan cell with a corner that lands near the
// sensor and near the stop, dilated by one scan cell. Scan corners first on every B-th line;
// then the other corners of a block of B x B scan cells only where the block can widen the
// square, has a corner that is not near and a point in it can be near.
inline Square passing_square(Context& cx, ThreadState& st, int path, int group) {
    const Plan& p = cx.plan;
    const double R = p.domain_radius;
    const int S = p.prepass.scan, n = S + 1;
    const int B = !p.prepass.exhaustive && S % 4 == 0 && S >= 8 ? 4 : 1, nb = S / B + 1;
    const double h = 2.0 * R / S;
    const PassTest near{p.prepass.coarse_margin_mm, 1.5};
    auto point = [&](int ix, int iy) { return std::array<double, 2>{-R + ix * h, -R + iy * h}; };
    Points pts;
    for (int iy = 0; iy < nb; ++iy)
        for (int ix = 0; ix < nb; ++ix) pts.push_back(point(ix * B, iy * B));
    const Probed lines = probe(cx, st, path, group, pts, {near}, false, B > 1 ? &near : nullptr);
    ScanBox box{S, S};
    for (int iy = 0; iy < nb; ++iy)
        for (int ix = 0; ix < nb; ++ix)
            if (lines.any[0][size_t(iy) * nb + ix]) box.add(ix * B, iy * B);
    if (B > 1) {
        std::vector<char> taken(size_t(n) * n, 0);
        std::vector<std::array<int, 2>> at;
        pts.clear();
        for (int by = 0; by < S / B; ++by)
            for (int bx = 0; bx < S / B; ++bx) {
                const auto& f = lines.any[0];
                const size_t c = size_t(by) * nb + bx;
                if (f[c] && f[c + 1] && f[c + nb] && f[c + nb + 1]) continue;  // inside
                if (!box.widens(bx * B, bx * B + B, by * B, by * B + B)) continue;
                if (cannot_pass(lines, nb, bx, by)) continue;
                for (int iy = by * B; iy <= by * B + B; ++iy)
                    for (int ix = bx * B; ix <= bx * B + B; ++ix) {
                        char& t = taken[size_t(iy) * n + ix];
                        if (t || (ix % B == 0 && iy % B == 0)) continue;
                        t = 1;
                        pts.push_back(point(ix, iy));
                        at.push_back({ix, iy});
                    }
            }
        const Probed fill = probe(cx, st, path, group, pts, {near}, false, nullptr);
        for (size_t i = 0; i < at.size(); ++i)
            if (fill.any[0][i]) box.add(at[i][0], at[i][1]);
    }
    if (box.hi_x < 0) return {};
    const int lo_x = std::max(box.lo_x, 0), lo_y = std::max(box.lo_y, 0);
    const int hi_x = std::min(box.hi_x, S - 1), hi_y = std::min(box.hi_y, S - 1);
    const int side = std::max(hi_x - lo_x, hi_y - lo_y) + 1;  // in scan cells
    const int x = std::min(lo_x, S - side), y = std::min(lo_y, S - side);
    return {-R + x * h, -R + y * h, side * h};
}

// Fine cells kept before the dilation (G x G): the whole of each full coarse cell, and in
// each refined coarse cell the fine cells with a passing corner.
inline std::vector<char> kept_fine_cells(Context& cx, ThreadState& st, int path, int group,
                                         const Mask& m, double side) {
    const Plan& p = cx.plan;
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1;
    std::vector<char> keep(size_t(G) * G, 0);
    const int nc = G0 + 1;
    const double hc = side / G0;
    Points pts;
    for (int iy = 0; iy < nc; ++iy)
        for (int ix = 0; ix < nc; ++ix) pts.push_back({m.x0 + ix * hc, m.y0 + iy * hc});
    const PassTest fine_test{p.prepass.fine_margin_mm, 1.02};
    const Probed coarse =
        probe(cx, st, path, group, pts, {{p.prepass.coarse_margin_mm, 1.5}, fine_test}, true,
              p.prepass.exhaustive ? nullptr : &fine_test);
    const std::vector<char>& near = coarse.any[0];
    auto corner = [&](const std::vector<char>& f, int ix, int iy) {
        return f[iy * nc + ix] | f[iy * nc + ix + 1] | f[(iy + 1) * nc + ix] |
               f[(iy + 1) * nc + ix + 1];
    };
    std::vector<char> full(size_t(G0) * G0, 0), refine(size_t(G0) * G0, 0);
    for (int iy = 0; iy < G0; ++iy)
        for (int ix = 0; ix < G0; ++ix) {
            for (const auto& f : coarse.last)
                full[iy * G0 + ix] |= f[iy * nc + ix] & f[iy * nc + ix + 1] &
                                      f[(iy + 1) * nc + ix] & f[(iy + 1) * nc + ix + 1];
            if (!corner(near, ix, iy)) continue;
            for (int dy = -1; dy <= 1; ++dy)
                for (int dx = -1; dx <= 1; ++dx) {
                    const int x = ix + dx, y = iy + dy;
                    if (x >= 0 && y >= 0 && x < G0 && y < G0) refine[y * G0 + x] = 1;
                }
        }
    // the fine grids of the refined coarse cells where a point can pass, evaluated in one
    // batch, each point once (neighbouring cells share their edges)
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
            if (!p.prepass.exhaustive && cannot_pass(coarse, nc, cxi, cy)) continue;
            refined.push_back(cy * G0 + cxi);
            for (int iy = 0; iy < nf; ++iy)
                for (int ix = 0; ix < nf; ++ix) {
                    int& at = point_of[size_t(cy * G1 + iy) * (G + 1) + cxi * G1 + ix];
                    if (at >= 0) continue;
                    at = int(pts.size());
                    pts.push_back({m.x0 + (cxi * G1 + ix) * m.cell, m.y0 + (cy * G1 + iy) * m.cell});
                }
        }
    if (refined.empty() || cx.cancelled()) return keep;
    const std::vector<char> fine_pass =
        probe(cx, st, path, group, pts, {fine_test}, false, nullptr).any[0];
    auto fine = [&](int X, int Y) { return fine_pass[point_of[size_t(Y) * (G + 1) + X]]; };
    for (int c : refined) {
        const int cy = c / G0, cxi = c % G0;
        for (int iy = 0; iy < G1; ++iy)
            for (int ix = 0; ix < G1; ++ix) {
                const int X = cxi * G1 + ix, Y = cy * G1 + iy;
                if (fine(X, Y) | fine(X + 1, Y) | fine(X, Y + 1) | fine(X + 1, Y + 1))
                    keep[size_t(Y) * G + X] = 1;
            }
    }
    return keep;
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
    const bool restricted = p.prepass.restrict_pupil && !cx.probe_jobs[path].empty();
    const detail::Square sq = restricted ? detail::passing_square(cx, st, path, group)
                                         : detail::Square{-R, -R, 2.0 * R};
    if (!(sq.side > 0.0)) return;
    m.x0 = sq.x0;
    m.y0 = sq.y0;
    m.cell = sq.side / G;
    const std::vector<char> keep = restricted ? detail::kept_fine_cells(cx, st, path, group, m, sq.side)
                                              : std::vector<char>(size_t(G) * G, 1);
    // dilate by one fine cell (rows, then columns) and keep the cells that meet the disc
    std::vector<char> rows(size_t(G) * G, 0);
    for (int iy = 0; iy < G; ++iy)
        for (int ix = 0; ix < G; ++ix)
            if (keep[size_t(iy) * G + ix])
                for (int x = std::max(ix - 1, 0); x <= std::min(ix + 1, G - 1); ++x)
                    rows[size_t(iy) * G + x] = 1;
    for (int iy = 0; iy < G; ++iy)
        for (int ix = 0; ix < G; ++ix) {
            bool any = false;
            for (int y = std::max(iy - 1, 0); y <= std::min(iy + 1, G - 1) && !any; ++y)
                any = rows[size_t(y) * G + ix];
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
