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
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

#include "fg_context.hpp"

namespace flaregen_render {

namespace detail {

// A landing test: sensor bounds widened by `margin` (mm), stop and rims widened by `slack`.
struct PassTest {
    double margin, slack;
};

using Points = std::vector<std::array<double, 2>>;

// One eval's constraint values of the bound test at every point (positive fails).
struct Values {
    int K = 0;
    long n = 0;
    std::unique_ptr<double[]> v;  // [k * n + point] (left unset until constraint_rows fills it)
    std::vector<double> worst;  // per point: the largest value (NaN if any is NaN)
    std::vector<int> worst_k;   // per point: its constraint
    const double* row(int k) const { return v.get() + size_t(k) * n; }
};

// The path's probe kernels at some points, per "eval" (a probe job and a probe of the group).
struct Probed {
    std::vector<std::vector<char>> any;   // [test][point]: some eval passes the test
    std::vector<std::vector<char>> last;  // [eval][point]: passes the last test (if asked)
    std::vector<Values> values;           // per eval: the bound test's values (if asked)
    std::vector<float> landing;           // the first eval's sensor points x, y (if asked)
};

inline int constraint_count(const Plan& p, const Job& job) {
    const int irises = p.iris.has_stop ? job.n_stops : (p.iris.blades >= 3 ? 1 : 0);
    return 4 + irises + job.n_rims;
}

// Constraint values of the packet's rays for test t, dimensionless, positive fails, into
// rows of `to` (point `at` on): the sensor's four sides, |s|^2 at each iris point against
// (stop radius * slack)^2 (the circle holds the polygon) and each rim; pass_mask passes a
// ray only where all are <= 0.
inline void constraint_rows(const Plan& p, const Job& job, const Packet& pk, const PassTest& t,
                            Values& to, long at) {
    const long n = pk.size;
    int k = 0;
    auto row = [&]() { return to.v.get() + size_t(k++) * to.n + at; };
    const double hw = float(p.grid.half_w() + t.margin), hh = float(p.grid.half_h() + t.margin);
    const float* ox = pk.out[job.out_x];
    const float* oy = pk.out[job.out_y];
    for (const auto& [o, h] : {std::pair{ox, hw}, std::pair{oy, hh}}) {
        double* plus = row();
        double* minus = row();
        const double inv = 1.0 / h;
        for (long r = 0; r < n; ++r) {
            plus[r] = o[r] * inv - 1.0;
            minus[r] = -o[r] * inv - 1.0;
        }
    }
    const double rs = p.iris.stop_radius * t.slack, inv_rs2 = 1.0 / (rs * rs);
    auto iris = [&](const float* sx, const float* sy) {
        double* c = row();
        for (long r = 0; r < n; ++r)
            c[r] = (double(sx[r]) * sx[r] + double(sy[r]) * sy[r]) * inv_rs2 - 1.0;
    };
    if (p.iris.has_stop) {
        for (int s = 0; s < job.n_stops; ++s)
            iris(pk.out[job.stop_cols[2 * s]], pk.out[job.stop_cols[2 * s + 1]]);
    } else if (p.iris.blades >= 3) {
        iris(pk.in[0], pk.in[1]);
    }
    for (int m = 0; m < job.n_rims; ++m) {
        const double limit = job.rim_r2[m] * t.slack * t.slack;
        const float* r2 = pk.out[job.rim_cols[m]];
        double* c = row();
        if (limit > 0.0)
            for (long r = 0; r < n; ++r) c[r] = r2[r] / limit - 1.0;
        else
            std::fill(c, c + n, 0.0);  // a rim of no radius: no bound from it
    }
}

// Fills the per-point largest values of `to` (its rows complete).
inline void find_worst(Values& to) {
    to.worst.assign(to.row(0), to.row(0) + to.n);
    to.worst_k.assign(to.n, 0);
    for (int k = 1; k < to.K; ++k) {
        const double* c = to.row(k);
        for (long r = 0; r < to.n; ++r)
            if (!(c[r] <= to.worst[r])) {  // larger, or NaN
                to.worst[r] = std::isnan(to.worst[r]) ? to.worst[r] : c[r];
                to.worst_k[r] = k;
            }
    }
}

// The probe kernels of `path` at pts, every point evaluated once for all the tests; with
// `last`, the per-eval flags of the last test; with `bound`, that test's constraint values;
// with `landing`, where the first eval's rays land.
inline Probed probe(Context& cx, ThreadState& st, int path, int group, const Points& pts,
                    const std::vector<PassTest>& tests, bool last, const PassTest* bound,
                    bool landing = false) {
    const Plan& p = cx.plan;
    const long n = long(pts.size());
    const size_t T = tests.size();
    Probed out;
    out.any.assign(T, std::vector<char>(pts.size(), 0));
    if (n == 0) return out;
    for (int j : cx.probe_jobs[path]) {
        const Job& job = p.jobs[j];
        auto ev = cx.make_evaluator(job);
        Packet pk;  // no larger than the points: a call per refined cell must stay cheap
        pk.reset(job.n_inputs, job.n_outputs, std::min(p.packet, n));
        for (const Probe& pr : p.probes) {
            if (pr.group != group) continue;
            std::vector<char> flags(last ? pts.size() : 0, 0);
            Values values;
            if (bound) {
                values.K = constraint_count(p, job);
                values.n = n;
                values.v.reset(new double[size_t(values.K) * n]);
            }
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
                        const char f = char(pk.pass[r]);
                        out.any[t][s + r] |= f;
                        if (last && t + 1 == T) flags[s + r] = f;
                    }
                }
                if (bound) constraint_rows(p, job, pk, *bound, values, s);
                if (landing && out.landing.size() < size_t(2 * n))
                    for (long r = 0; r < pk.size; ++r) {
                        out.landing.push_back(pk.out[job.out_x][r]);
                        out.landing.push_back(pk.out[job.out_y][r]);
                    }
            }
            if (last) out.last.push_back(std::move(flags));
            if (bound) {
                find_worst(values);
                out.values.push_back(std::move(values));
            }
        }
    }
    return out;
}

// Test t at pts, eval by eval (as `probe`), where only `any` matters: point i is evaluated
// only while it has not passed and needed(i) holds (checked as it joins a packet, so a pass
// in one packet can spare points of the next); passed(i) is called at its first pass.
// Whatever needed() spares, every point that can change the caller's result is evaluated.
// needed(i), once false, must stay false (a point it spares is not asked again).
template <typename Needed, typename Passed>
inline void probe_while(Context& cx, ThreadState& st, int path, int group, const Points& pts,
                        const PassTest& t, Needed&& needed, Passed&& passed) {
    const Plan& p = cx.plan;
    const long n = long(pts.size());
    if (n == 0) return;
    std::vector<char> done(pts.size(), 0);
    std::vector<long> batch;
    for (int j : cx.probe_jobs[path]) {
        const Job& job = p.jobs[j];
        auto ev = cx.make_evaluator(job);
        Packet pk;
        pk.reset(job.n_inputs, job.n_outputs, std::min(p.packet, n));
        for (const Probe& pr : p.probes) {
            if (pr.group != group) continue;
            for (long i = 0; i < n;) {
                batch.clear();
                for (; i < n && long(batch.size()) < pk.capacity; ++i) {
                    if (done[i]) continue;
                    if (needed(i)) batch.push_back(i);
                    else done[i] = 1;
                }
                if (batch.empty()) break;
                pk.size = long(batch.size());
                for (long r = 0; r < pk.size; ++r) {
                    pk.in[0][r] = float(pts[batch[r]][0]);
                    pk.in[1][r] = float(pts[batch[r]][1]);
                    pk.in[2][r] = float(pr.dx);
                    pk.in[3][r] = float(pr.dy);
                    if (job.n_inputs > 4) pk.in[4][r] = float(job.wavelength_nm);
                }
                cx.evaluate(st, *ev, pk);
                st.counters[j].prepass += pk.size;
                cx.aperture.pass_mask(job, pk, t.margin, t.slack, pk.pass.data());
                for (long r = 0; r < pk.size; ++r)
                    if (pk.pass[r]) {
                        done[batch[r]] = 1;
                        passed(batch[r]);
                    }
            }
        }
    }
}

constexpr double kFailBy = 1e-4;  // a bound above this fails (float rounding is below it)

inline double lower_bound(const double* f, int n, int i, int j) {
    auto at = [&](int x, int y) { return f[size_t(y) * n + x]; };
    const double c[4] = {at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1)};
    for (double v : c)
        if (!std::isfinite(v)) return NAN;
    const double lo = std::min(std::min(c[0], c[1]), std::min(c[2], c[3]));
    if (lo <= kFailBy) return lo;  // a corner passes, or nearly
    const double hi = std::max(std::max(c[0], c[1]), std::max(c[2], c[3]));
    double dxx = 0.0, dyy = 0.0;
    for (int b = j; b <= j + 1; ++b)
        for (int a = i; a <= i + 1; ++a) {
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
    const size_t c = size_t(j) * n + i;
    for (const Values& eval : pr.values) {
        // the constraint that fails most at the first corner first: usually it fails all over
        if (!(eval.worst[c] > kFailBy)) return false;  // passes there, or nearly, or NaN
        const int worst = eval.worst_k[c];
        bool fails = lower_bound(eval.row(worst), n, i, j) > kFailBy;
        for (int k = 0; k < eval.K && !fails; ++k)
            fails = k != worst && lower_bound(eval.row(k), n, i, j) > kFailBy;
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
        // a corner that cannot widen the square (as it has grown so far) cannot change it
        probe_while(
            cx, st, path, group, pts, near,
            [&](long i) { return box.widens(at[i][0], at[i][0], at[i][1], at[i][1]); },
            [&](long i) { box.add(at[i][0], at[i][1]); });
    }
    if (box.hi_x < 0) return {};
    const int lo_x = std::max(box.lo_x, 0), lo_y = std::max(box.lo_y, 0);
    const int hi_x = std::min(box.hi_x, S - 1), hi_y = std::min(box.hi_y, S - 1);
    const int side = std::max(hi_x - lo_x, hi_y - lo_y) + 1;  // in scan cells
    const int x = std::min(lo_x, S - side), y = std::min(lo_y, S - side);
    return {-R + x * h, -R + y * h, side * h};
}

// Flags of an n x n grid, a row of 64-bit words per grid row.
struct Bits {
    int n, words;
    std::vector<uint64_t> w;
    explicit Bits(int size) : n(size), words((size + 63) / 64), w(size_t(size) * words, 0) {}
    void set(int x, int y) { w[size_t(y) * words + x / 64] |= uint64_t(1) << (x % 64); }
    uint64_t* row(int y) { return w.data() + size_t(y) * words; }
    const uint64_t* row(int y) const { return w.data() + size_t(y) * words; }
    uint64_t last_mask() const { return n % 64 ? (uint64_t(1) << (n % 64)) - 1 : ~uint64_t(0); }
    // whether a flag of row y in columns x0..x1 - 1 is set
    bool any(int x0, int x1, int y) const {
        const uint64_t* r = row(y);
        for (int i = x0 / 64; i <= (x1 - 1) / 64; ++i) {
            const int a = std::max(x0 - 64 * i, 0), b = std::min(x1 - 64 * i, 64);
            const uint64_t mask = (b == 64 ? ~uint64_t(0) : (uint64_t(1) << b) - 1) &
                                  ~((uint64_t(1) << a) - 1);
            if (r[i] & mask) return true;
        }
        return false;
    }
    void fill() {
        for (int y = 0; y < n; ++y) {
            std::fill(row(y), row(y) + words, ~uint64_t(0));
            row(y)[words - 1] &= last_mask();
        }
    }
};

// `k` dilated by one cell (in each row, then across rows).
inline Bits dilated(const Bits& k) {
    Bits h(k.n), out(k.n);
    const int W = k.words;
    for (int y = 0; y < k.n; ++y) {
        const uint64_t* r = k.row(y);
        uint64_t* o = h.row(y);
        for (int i = 0; i < W; ++i) {
            const uint64_t left = r[i] << 1 | (i > 0 ? r[i - 1] >> 63 : 0);
            const uint64_t right = r[i] >> 1 | (i + 1 < W ? r[i + 1] << 63 : 0);
            o[i] = r[i] | left | right;
        }
        o[W - 1] &= k.last_mask();
    }
    for (int y = 0; y < k.n; ++y) {
        uint64_t* o = out.row(y);
        for (int d = -1; d <= 1; ++d)
            if (y + d >= 0 && y + d < k.n)
                for (int i = 0; i < W; ++i) o[i] |= h.row(y + d)[i];
    }
    return out;
}

// Clears the cells of mask m's grid that do not meet the domain disc (radius R). A row's
// cells that meet it are one run, so each row tests its cells inwards from both ends.
inline void clip_to_disc(Bits& k, const Mask& m, double R) {
    for (int iy = 0; iy < k.n; ++iy) {
        const double y0 = m.y0 + iy * m.cell, ny = std::clamp(0.0, y0, y0 + m.cell);
        auto meets = [&](int ix) {
            const double x0 = m.x0 + ix * m.cell, nx = std::clamp(0.0, x0, x0 + m.cell);
            return nx * nx + ny * ny <= R * R;
        };
        uint64_t* r = k.row(iy);
        int lo = 0, hi = k.n - 1;
        for (; lo <= hi && !meets(lo); ++lo) r[lo / 64] &= ~(uint64_t(1) << (lo % 64));
        for (; hi > lo && !meets(hi); --hi) r[hi / 64] &= ~(uint64_t(1) << (hi % 64));
    }
}

// For a path that is only rasterised (the raster needs the mask's roots alone), the coarse
// cells that are surely roots: the dilation of a kept fine cell reaches a fine cell of theirs
// that meets the domain disc (as prepass dilates and clips). A fine point whose passing could
// only keep cells whose dilation reaches sure roots cannot change the roots.
class SureRoots {
public:
    SureRoots(const Mask& m, int coarse, int fine, double R)
        : m_(m), G0_(coarse), G1_(fine), R2_(R * R * (1.0 + 1e-9)),
          sure_(size_t(coarse) * coarse, 0), coarse_of_(size_t(coarse) * fine + 4) {
        // coarse_of_[i + 2]: the coarse cell of fine cell i, for i = -2 .. G + 1 (clamped)
        for (int i = -2; i < coarse * fine + 2; ++i)
            coarse_of_[size_t(i + 2)] = std::clamp(i, 0, coarse * fine - 1) / fine;
    }
    // Fine cell (x, y) is kept: its 3 x 3 neighbourhood is grown.
    void kept(int x, int y) { mark(x - 1, y - 1, x + 2, y + 2); }
    // Coarse cell (cx, cy) is kept whole.
    void kept_whole(int cx, int cy) {
        mark(cx * G1_ - 1, cy * G1_ - 1, (cx + 1) * G1_ + 1, (cy + 1) * G1_ + 1);
    }
    // Whether keeping the fine cells around lattice point (X, Y) could add a root: a coarse
    // cell that their 3 x 3 neighbourhoods reach is not sure (the disc aside).
    bool could_add(int X, int Y) const {  // (fine cells X - 2 .. X + 1, Y - 2 .. Y + 1)
        const int x0 = coarse_of_[size_t(X)], x1 = coarse_of_[size_t(X) + 3];
        const int y0 = coarse_of_[size_t(Y)], y1 = coarse_of_[size_t(Y) + 3];
        for (int cy = y0; cy <= y1; ++cy)
            for (int cx = x0; cx <= x1; ++cx)
                if (!sure_[size_t(cy) * G0_ + cx]) return true;
        return false;
    }

private:
    // Marks sure each coarse cell whose part of fine cells x0..x1 - 1, y0..y1 - 1 (clipped
    // to the grid) meets the disc.
    void mark(int x0, int y0, int x1, int y1) {
        const int G = G0_ * G1_;
        x0 = std::max(x0, 0), y0 = std::max(y0, 0), x1 = std::min(x1, G), y1 = std::min(y1, G);
        for (int cy = y0 / G1_; cy * G1_ < y1; ++cy)
            for (int cx = x0 / G1_; cx * G1_ < x1; ++cx) {
                char& sure = sure_[size_t(cy) * G0_ + cx];
                if (sure) continue;
                const int a = std::max(x0, cx * G1_), b = std::min(x1, (cx + 1) * G1_);
                const int c = std::max(y0, cy * G1_), d = std::min(y1, (cy + 1) * G1_);
                const double nx = std::clamp(0.0, m_.x0 + a * m_.cell, m_.x0 + b * m_.cell);
                const double ny = std::clamp(0.0, m_.y0 + c * m_.cell, m_.y0 + d * m_.cell);
                sure = nx * nx + ny * ny <= R2_;
            }
    }
    const Mask& m_;
    int G0_, G1_;
    double R2_;  // the disc's radius squared, widened for rounding (never too small)
    std::vector<char> sure_;
    std::vector<int> coarse_of_;
};

// The fine cells of the refined coarse cells (`refined`) with a corner that passes the fine
// test, set in `keep`: every fine lattice point evaluated once for every eval (the reference
// for keep_passing_corners).
inline void keep_every_passing_corner(Context& cx, ThreadState& st, int path, int group,
                                      const Mask& m, const PassTest& test,
                                      const std::vector<int>& refined, Bits& keep) {
    const Plan& p = cx.plan;
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1;
    std::vector<int> point_of(size_t(G + 1) * (G + 1), -1);  // lattice point -> pts index
    Points pts;
    for (int c : refined) {
        const int X0 = (c % G0) * G1, Y0 = (c / G0) * G1;
        for (int Y = Y0; Y <= Y0 + G1; ++Y)
            for (int X = X0; X <= X0 + G1; ++X) {
                int& at = point_of[size_t(Y) * (G + 1) + X];
                if (at >= 0) continue;
                at = int(pts.size());
                pts.push_back({m.x0 + X * m.cell, m.y0 + Y * m.cell});
            }
    }
    const std::vector<char> pass = probe(cx, st, path, group, pts, {test}, false, nullptr).any[0];
    auto fine = [&](int X, int Y) { return pass[point_of[size_t(Y) * (G + 1) + X]]; };
    for (int c : refined) {
        const int X0 = (c % G0) * G1, Y0 = (c / G0) * G1;
        for (int Y = Y0; Y < Y0 + G1; ++Y)
            for (int X = X0; X < X0 + G1; ++X)
                if (fine(X, Y) | fine(X + 1, Y) | fine(X, Y + 1) | fine(X + 1, Y + 1))
                    keep.set(X, Y);
    }
}

// The fine cells of the refined coarse cells (`refined`) with a corner that passes the fine
// test, set in `keep`. A corner is evaluated only while a refined cell at it is not kept yet:
// first the corners with even lattice coordinates (one per fine cell), then those with odd
// ones (the opposite corner), then the rest, each eval by eval; a corner shared with the
// coarse grid (spacing hc) takes its flag (`coarse_pass`, any eval) from there. With `roots`
// (a path only rasterised), a corner is evaluated only while it could also add a root.
inline void keep_passing_corners(Context& cx, ThreadState& st, int path, int group,
                                 const Mask& m, const PassTest& test, double hc,
                                 const std::vector<char>& coarse_pass,
                                 const std::vector<int>& refined, Bits& keep, SureRoots* roots) {
    const Plan& p = cx.plan;
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1, nc = G0 + 1;
    // open[(Y + 1) * W + X + 1]: fine cell (X, Y) is refined and not kept yet (a border of
    // closed cells around the grid)
    const int W = G + 2;
    std::vector<char> open(size_t(W) * W, 0);
    for (int c : refined) {
        const int X0 = (c % G0) * G1, Y0 = (c / G0) * G1;
        for (int Y = Y0; Y < Y0 + G1; ++Y)
            std::fill_n(open.begin() + (size_t(Y) + 1) * W + X0 + 1, G1, char(1));
    }
    // the cells at lattice point (X, Y): (X - 1, Y - 1) .. (X, Y)
    auto keep_around = [&](int X, int Y) {
        for (int y = Y - 1; y <= Y; ++y)
            for (int x = X - 1; x <= X; ++x) {
                char& o = open[size_t(y + 1) * W + x + 1];
                if (o) {
                    o = 0;
                    keep.set(x, y);
                    if (roots) roots->kept(x, y);
                }
            }
    };
    auto needed = [&](int X, int Y) {
        const char* o = open.data() + size_t(Y) * W + X;
        return (o[0] | o[1] | o[W] | o[W + 1]) != 0 && (!roots || roots->could_add(X, Y));
    };
    std::vector<char> seen(size_t(G + 1) * (G + 1), 0);
    std::array<std::vector<std::array<int, 2>>, 3> phase;  // lattice points per phase
    for (int c : refined) {
        const int cxi = c % G0, cy = c / G0, X0 = cxi * G1, Y0 = cy * G1;
        for (int iy = 0; iy <= G1; ++iy)
            for (int ix = 0; ix <= G1; ++ix) {
                const int X = X0 + ix, Y = Y0 + iy;
                char& s = seen[size_t(Y) * (G + 1) + X];
                if (s) continue;
                s = 1;
                const bool corner = (ix == 0 || ix == G1) && (iy == 0 || iy == G1);
                const int bx = cxi + (ix == G1), by = cy + (iy == G1);
                if (corner && m.x0 + X * m.cell == m.x0 + bx * hc &&
                    m.y0 + Y * m.cell == m.y0 + by * hc) {  // the coarse grid evaluated it
                    if (coarse_pass[size_t(by) * nc + bx]) keep_around(X, Y);
                    continue;
                }
                phase[X % 2 == Y % 2 ? Y % 2 : 2].push_back({X, Y});
            }
    }
    Points pts;
    for (const auto& at : phase) {
        if (cx.cancelled()) return;
        pts.clear();
        for (const auto& [X, Y] : at) pts.push_back({m.x0 + X * m.cell, m.y0 + Y * m.cell});
        probe_while(
            cx, st, path, group, pts, test,
            [&](long i) { return needed(at[i][0], at[i][1]); },
            [&](long i) { keep_around(at[i][0], at[i][1]); });
    }
}

// Fine cells kept before the dilation (G x G): the whole of each full coarse cell, and in
// each refined coarse cell the fine cells with a passing corner; into `landing`, the sensor
// points (x, y) of the coarse grid's (G0 + 1)^2 corners at the first probe.
inline Bits kept_fine_cells(Context& cx, ThreadState& st, int path, int group, const Mask& m,
                            double side, std::vector<float>& landing) {
    const Plan& p = cx.plan;
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1;
    Bits keep(G);
    const int nc = G0 + 1;
    const double hc = side / G0;
    Points pts;
    for (int iy = 0; iy < nc; ++iy)
        for (int ix = 0; ix < nc; ++ix) pts.push_back({m.x0 + ix * hc, m.y0 + iy * hc});
    const PassTest fine_test{p.prepass.fine_margin_mm, 1.02};
    Probed coarse =
        probe(cx, st, path, group, pts, {{p.prepass.coarse_margin_mm, 1.5}, fine_test}, true,
              p.prepass.exhaustive ? nullptr : &fine_test, true);
    landing = std::move(coarse.landing);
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
    std::vector<int> refined;  // coarse cells whose fine grid is evaluated, in order
    SureRoots sure(m, G0, G1, p.domain_radius);
    for (int cy = 0; cy < G0; ++cy)
        for (int cxi = 0; cxi < G0; ++cxi) {
            if (full[cy * G0 + cxi]) {
                for (int iy = 0; iy < G1; ++iy)
                    for (int ix = 0; ix < G1; ++ix) keep.set(cxi * G1 + ix, cy * G1 + iy);
                sure.kept_whole(cxi, cy);
                continue;
            }
            if (!refine[cy * G0 + cxi]) continue;
            if (!p.prepass.exhaustive && cannot_pass(coarse, nc, cxi, cy)) continue;
            refined.push_back(cy * G0 + cxi);
        }
    if (refined.empty() || cx.cancelled()) return keep;
    if (p.prepass.exhaustive) {
        keep_every_passing_corner(cx, st, path, group, m, fine_test, refined, keep);
        return keep;
    }
    keep_passing_corners(cx, st, path, group, m, fine_test, hc, coarse.any[1], refined, keep,
                         cx.splats[path] ? nullptr : &sure);
    return keep;
}

// The area (pixels) of the roots' sensor image inside the image, from the coarse corners'
// landing points (kept_fine_cells): per root, its corners' quadrilateral times the share of
// its box inside the image. An estimate of the raster's pixel work per wavelength (for the
// units' assignment to threads).
inline double image_area_px(const Plan& p, const std::vector<int>& roots,
                            const std::vector<float>& at) {
    const int nc = p.prepass.coarse + 1;
    if (at.size() != size_t(2 * nc * nc)) return 0.0;
    const double hw = p.grid.half_w(), hh = p.grid.half_h();
    double area = 0.0;
    for (size_t r = 0; r < roots.size(); r += 2) {
        const int cxi = roots[r], cy = roots[r + 1];
        const int k[4] = {cy * nc + cxi, cy * nc + cxi + 1, (cy + 1) * nc + cxi + 1,
                          (cy + 1) * nc + cxi};  // around the cell
        double x[4], y[4];
        for (int i = 0; i < 4; ++i) {
            x[i] = at[2 * k[i]];
            y[i] = at[2 * k[i] + 1];
        }
        const double quad =
            0.5 * std::fabs((x[2] - x[0]) * (y[3] - y[1]) - (x[3] - x[1]) * (y[2] - y[0]));
        const double x0 = std::min({x[0], x[1], x[2], x[3]});
        const double x1 = std::max({x[0], x[1], x[2], x[3]});
        const double y0 = std::min({y[0], y[1], y[2], y[3]});
        const double y1 = std::max({y[0], y[1], y[2], y[3]});
        const double box = (x1 - x0) * (y1 - y0);
        const double inside = std::max(0.0, std::min(x1, hw) - std::max(x0, -hw)) *
                              std::max(0.0, std::min(y1, hh) - std::max(y0, -hh));
        const double share = box > 0.0 ? inside / box : 0.0;
        if (std::isfinite(quad) && std::isfinite(share)) area += quad * share;
    }
    return area / (p.grid.pixel_mm * p.grid.pixel_mm);
}

}  // namespace detail

inline void prepass(Context& cx, ThreadState& st, int path, int group) {
    const Plan& p = cx.plan;
    Mask& m = cx.mask(path, group);
    const int G0 = p.prepass.coarse, G1 = p.prepass.fine, G = G0 * G1;
    const double R = p.domain_radius;
    m.cells.clear();
    m.roots.clear();
    m.kept = 0;
    m.image_px = 0.0;
    m.grid = G;
    const bool restricted = p.prepass.restrict_pupil && !cx.probe_jobs[path].empty();
    const detail::Square sq = restricted ? detail::passing_square(cx, st, path, group)
                                         : detail::Square{-R, -R, 2.0 * R};
    if (!(sq.side > 0.0)) return;
    m.x0 = sq.x0;
    m.y0 = sq.y0;
    m.cell = sq.side / G;
    std::vector<float> landing;
    detail::Bits keep = restricted
                            ? detail::kept_fine_cells(cx, st, path, group, m, sq.side, landing)
                            : detail::Bits(G);
    if (!restricted) keep.fill();
    // dilate by one fine cell and keep the cells that meet the domain disc
    detail::Bits grown = detail::dilated(keep);
    detail::clip_to_disc(grown, m, R);
    for (int iy = 0; iy < G; ++iy)
        for (int i = 0; i < grown.words; ++i) m.kept += __builtin_popcountll(grown.row(iy)[i]);
    if (cx.splats[path])
        for (int iy = 0; iy < G; ++iy)
            for (int i = 0; i < grown.words; ++i)
                for (uint64_t b = grown.row(iy)[i]; b; b &= b - 1)
                    m.cells.insert(m.cells.end(), {64 * i + __builtin_ctzll(b), iy});
    // the coarse cells holding a kept cell, row by row (a raster path's pre-pass may keep
    // fewer fine cells than it could, never fewer of these)
    for (int by = 0; by < G0; ++by)
        for (int bx = 0; bx < G0; ++bx)
            for (int iy = by * G1; iy < by * G1 + G1; ++iy)
                if (grown.any(bx * G1, bx * G1 + G1, iy)) {
                    m.roots.insert(m.roots.end(), {bx, by});
                    break;
                }
    m.image_px = detail::image_area_px(p, m.roots, landing);
}

}  // namespace flaregen_render
