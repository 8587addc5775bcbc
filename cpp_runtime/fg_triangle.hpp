// One triangle of the raster method into the colour planes of its job's layer. Plain C++.
//
// A triangle carries the power that enters its pupil triangle (exact, from lattice
// coordinates). Irradiance inside it is the linear interpolation of the vertices' analytic
// irradiance, scaled so that the triangle deposits exactly its power over its sensor area
// (without Jacobian outputs: flat, power / area); a triangle smaller than `splat_area_px` is
// splatted at its centroid instead. Every edge constraint is interpolated per pixel and
// turned into a signed distance in pixels: coverage = clamp(0.5 - max_i d_i, 0, 1). Pixels
// are sampled at their centres with a top-left fill rule, so triangles that share an edge
// never both count a pixel.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif

#include "fg_context.hpp"

namespace flaregen_render {

namespace detail {

// The fraction of a triangle where an affine function with vertex values a, b, c is <= 0.
inline double inside_fraction(double a, double b, double c) {
    const int outside = (a > 0) + (b > 0) + (c > 0);
    if (outside == 0) return 1.0;
    if (outside == 3) return 0.0;
    if (outside == 1) {  // cut off the corner whose value is positive
        const double p = a > 0 ? a : b > 0 ? b : c;
        const double q = a > 0 ? b : a, r = c > 0 ? b : c;
        return 1.0 - (p / (p - q)) * (p / (p - r));
    }
    const double n = a <= 0 ? a : b <= 0 ? b : c;  // the one corner inside
    const double q = a <= 0 ? b : a, r = c <= 0 ? b : c;
    return (n / (n - q)) * (n / (n - r));
}

// a * b + c, rounded the same way wherever it is written: fused where the target has FMA
// (std::fma is then one instruction), else unfused (nothing can be contracted without FMA).
template <typename T>  // float or double
inline T mul_add(T a, T b, T c) {
#ifdef __FMA__
    return std::fma(a, b, c);
#else
    return a * b + c;
#endif
}

// One side of a triangle as its edge function w(x, y) = ex x + ey y + e0, positive on the
// triangle's side. It is computed from the side's endpoints in one fixed order (the lower
// by y, then by x, first) and negated for the other direction, so that the two triangles
// sharing a side evaluate exactly opposite values at every point: with the top-left rule
// where w = 0, a pixel centre on the side goes to exactly one of them.
struct Edge {
    double ex = 0.0, ey = 0.0, e0 = 0.0;
    bool top_left = false;
    Edge() = default;
    // the side from p to q, with the triangle on its left (counter-clockwise)
    Edge(double px, double py, double qx, double qy) {
        const bool flip = qy < py || (qy == py && qx < px);
        const double ax = flip ? qx : px, ay = flip ? qy : py;
        const double bx = flip ? px : qx, by = flip ? py : qy;
        ex = -(by - ay);
        ey = bx - ax;
        e0 = -mul_add(ex, ax, ey * ay);
        if (flip) {
            ex = -ex;
            ey = -ey;
            e0 = -e0;
        }
        top_left = (qy == py && qx < px) || (qy > py);
    }
    // Whether the point (a pixel centre) is inside this side: the exact test.
    bool inside(double px, double py) const {
        const double w = mul_add(ex, px, mul_add(ey, py, e0));
        return w > 0 || (w == 0 && top_left);
    }
};

// Each row's span of pixel centres inside a triangle (columns x_lo..x_hi of rows y0..y1).
// A side that is not horizontal crosses row py at x = t(py) + 1/2, t = s py + c: a pixel x is
// inside a side bounding from the left (ex > 0) when x > t, from the right when x < t. The
// estimate of t is trusted when it is farther than `tol` from an integer, `tol` bounding
// both its rounding error and that of the edge function (in pixels): then every pixel
// takes the side the exact test would give it. Otherwise (rarely) the one pixel in doubt
// takes the exact test, and a side too steep for the estimate is searched by exact tests.
class RowSpans {
public:
    RowSpans() = default;
    // The sides of a triangle or of a convex quadrilateral (n = 3 or 4).
    RowSpans(const Edge* edges, int n, int x_lo, int x_hi, int y0, int y1)
        : x_lo_(x_lo), x_hi_(x_hi), lo_t_(x_lo - 1.5), hi_t_(x_hi + 1.5), n_sides_(n) {
        const double X = std::max(std::fabs(x_lo), std::fabs(x_hi)) + 1.0;
        const double Y = std::max(std::fabs(y0), std::fabs(y1)) + 1.0;
        // The fast path's lanes: 0 and 1 bound from the left, 2 and 3 from the right (a
        // triangle has one or two sides of each kind, a convex quadrilateral up to three: it
        // then takes the exact path), 4 takes a horizontal side and 5 a third of one kind; a
        // lane left unused bounds nothing. Filled without branches (a side's kind is a coin
        // toss).
        for (int k = 0; k < kLanes; ++k) {
            lane_s_[k] = 0.0;
            lane_c_[k] = k < 2 ? -1e300 : 1e300;
            lane_tol_[k] = 0.0;
        }
        int n_left = 0, n_right = 0;
        bool steep = false;
        for (int k = 0; k < n; ++k) {
            const Edge& e = edges[k];
            const double inv = 1.0 / e.ex;
            Side& side = sides_[k];
            side.edge = e;
            side.s = -e.ey * inv;
            side.c = -e.e0 * inv - 0.5;
            side.tol = 16.0 * kUlp * (X + std::fabs(side.s) * Y + std::fabs(side.c) + 1.0);
            side.kind = e.ex > 0 ? kLeft : e.ex < 0 ? kRight : kHorizontal;
            const int lane = side.kind == kLeft    ? (n_left < 2 ? n_left : 5)
                             : side.kind == kRight ? (n_right < 2 ? 2 + n_right : 5)
                                                   : 4;
            n_left += side.kind == kLeft;
            n_right += side.kind == kRight;
            lane_s_[lane] = side.s;
            lane_c_[lane] = side.c;
            lane_tol_[lane] = side.tol;
            // a horizontal side, or one whose estimate cannot be trusted (also where its
            // numbers are not finite), takes the exact path
            steep |= side.kind == kHorizontal || !(side.tol < 0.25);
        }
        slow_ = steep || n_left > 2 || n_right > 2;
    }

    // The spans of rows y .. y + n - 1: pixels x0[i]..x1[i] of row y + i are inside (none
    // when x0[i] > x1[i]); the arrays hold n rounded up to a multiple of 4.
    void rows(int y, int n, int* x0, int* x1) const {
        if (slow_) {
            for (int i = 0; i < n; ++i) exact_row(y + i + 0.5, &x0[i], &x1[i]);
            return;
        }
#if defined(__AVX2__) && defined(__FMA__)
        // four rows at a time, lane i row y + i: both left sides raise x0, both right sides
        // lower x1
        const __m256d lo_t = _mm256_set1_pd(lo_t_), hi_t = _mm256_set1_pd(hi_t_);
        const __m256d one = _mm256_set1_pd(1.0);
        for (int i = 0; i < n; i += 4) {
            const __m256d py = _mm256_add_pd(_mm256_set1_pd(y + i + 0.5),
                                             _mm256_setr_pd(0.0, 1.0, 2.0, 3.0));
            __m128i lo = _mm_set1_epi32(x_lo_), hi = _mm_set1_epi32(x_hi_);
            __m256d doubt = _mm256_setzero_pd();
            for (int k = 0; k < 4; ++k) {
                const __m256d t = _mm256_min_pd(
                    _mm256_max_pd(_mm256_fmadd_pd(_mm256_set1_pd(lane_s_[k]), py,
                                                  _mm256_set1_pd(lane_c_[k])), lo_t),
                    hi_t);
                const __m256d f = _mm256_floor_pd(t), d = _mm256_sub_pd(t, f);
                const __m256d tol = _mm256_set1_pd(lane_tol_[k]);
                doubt = _mm256_or_pd(doubt, _mm256_cmp_pd(d, tol, _CMP_LT_OQ));
                doubt = _mm256_or_pd(doubt, _mm256_cmp_pd(_mm256_sub_pd(one, d), tol, _CMP_LT_OQ));
                const __m128i fi = _mm256_cvttpd_epi32(f);
                if (k < 2) lo = _mm_max_epi32(lo, _mm_add_epi32(fi, _mm_set1_epi32(1)));
                else hi = _mm_min_epi32(hi, fi);
            }
            _mm_storeu_si128(reinterpret_cast<__m128i*>(x0 + i), lo);
            _mm_storeu_si128(reinterpret_cast<__m128i*>(x1 + i), hi);
            for (int mask = _mm256_movemask_pd(doubt); mask != 0; mask &= mask - 1) {
                const int r = i + __builtin_ctz(unsigned(mask));
                if (r < n) exact_row(y + r + 0.5, &x0[r], &x1[r]);
            }
        }
#else
        for (int i = 0; i < n; ++i) {
            const double py = y + i + 0.5;
            bool doubt = false;
            int lo = x_lo_, hi = x_hi_;
            for (int k = 0; k < 4; ++k) {
                const double t = clamp(lane_s_[k] * py + lane_c_[k]), f = std::floor(t), d = t - f;
                doubt |= (d < lane_tol_[k]) | (1.0 - d < lane_tol_[k]);
                if (k < 2) lo = std::max(lo, int(f) + 1);
                else hi = std::min(hi, int(f));
            }
            x0[i] = lo;
            x1[i] = hi;
            if (doubt) exact_row(py, &x0[i], &x1[i]);
        }
#endif
    }

private:
    static constexpr double kUlp = 1.1102230246251565e-16;  // 2^-53, a rounding's relative error
    enum Kind { kLeft, kRight, kHorizontal };
    struct Side {
        Edge edge;
        double s, c, tol;
        Kind kind;
        bool steep() const { return !(tol < 0.25); }  // exact tests only
    };
    double clamp(double t) const { return std::min(std::max(t, lo_t_), hi_t_); }
    // Row py side by side, every doubt settled by the exact test.
    void exact_row(double py, int* x0, int* x1) const {
        *x0 = x_lo_;
        *x1 = x_hi_;
        for (int k = 0; k < n_sides_; ++k) {
            const Side& side = sides_[k];
            if (side.kind == kHorizontal && !side.edge.inside(0.0, py)) *x1 = *x0 - 1;
            if (*x0 > *x1) return;
            if (side.kind == kLeft) *x0 = std::max(*x0, first(side, py));
            if (side.kind == kRight) *x1 = std::min(*x1, last(side, py));
        }
    }
    // The first pixel inside a left side (x_hi + 1 if none), and the last inside a right one
    // (x_lo - 1 if none), within x_lo..x_hi.
    int first(const Side& side, double py) const {
        if (side.steep()) return search(side.edge, py, true);
        const double t = clamp(side.s * py + side.c), n = std::floor(t + 0.5);
        if (std::fabs(t - n) >= side.tol) return int(std::floor(t)) + 1;
        return side.edge.inside(n + 0.5, py) ? int(n) : int(n) + 1;
    }
    int last(const Side& side, double py) const {
        if (side.steep()) return search(side.edge, py, false);
        const double t = clamp(side.s * py + side.c), n = std::floor(t + 0.5);
        if (std::fabs(t - n) >= side.tol) return int(std::floor(t));
        return side.edge.inside(n + 0.5, py) ? int(n) : int(n) - 1;
    }
    // Bisection on exact tests (inside is monotonic along the row): the first pixel inside
    // a left side, or the last inside a right one.
    int search(const Edge& e, double py, bool left) const {
        int a = x_lo_, b = x_hi_ + 1;  // left: first inside in [a, b); right: first outside
        while (a < b) {
            const int m = a + (b - a) / 2;
            if (e.inside(m + 0.5, py) == left) b = m;
            else a = m + 1;
        }
        return left ? a : a - 1;
    }
    int x_lo_ = 0, x_hi_ = -1;
    double lo_t_ = 0.0, hi_t_ = 0.0;
    static constexpr int kLanes = 6;
    Side sides_[4];
    double lane_s_[kLanes], lane_c_[kLanes], lane_tol_[kLanes];
    int n_sides_ = 0;
    bool slow_ = true;
};

// An affine function over the image, d(x, y) = gx x + gy y + g0.
struct PlaneD {
    double gx, gy, g0;
};

// Where an active constraint puts a pixel wholly outside (its distance, as the span
// computes it, >= 0.5: coverage <= 0), the span adds nothing there if the irradiance is
// >= 0: this narrows each row's span by the constraints' edges, shifted by a margin far above
// the distances' rounding errors (1e-12 of their terms' size against 2^-52), to pixels that
// may add something. The span's own tests then decide each of those as before, so the image
// does not change. A constraint whose crossing cannot be bounded so (an edge nearly along the
// rows, or numbers that are not finite) cuts nothing.
class OutsideCut {
public:
    // The active constraints' planes (unit gradients) over pixels x_lo..x_hi, rows y0..y1,
    // and the irradiance rho there.
    OutsideCut(const PlaneD* active, int n, const PlaneD& rho, int x_lo, int x_hi, int y0,
               int y1)
        : lo_t_(x_lo - 2.0), hi_t_(x_hi + 2.0) {
        const double X = std::max(std::fabs(x_lo), std::fabs(x_hi)) + 1.0;
        const double Y = std::max(std::fabs(y0), std::fabs(y1)) + 1.0;
        for (int k = 0; k < n && n_ < kMax; ++k) {
            const double gx = active[k].gx, gy = active[k].gy, g0 = active[k].g0;
            const double margin =
                1e-12 * (std::fabs(gx) * X + std::fabs(gy) * Y + std::fabs(g0) + 1.0);
            // pixel centres x + 1/2 beyond the shifted edge: x >= t (gx > 0) or x <= t (gx < 0),
            // t = s y + c, within `tol` of the exact crossing
            const double s = -gy / gx, c = (0.5 + margin - g0) / gx - 0.5;
            const double tol =
                1e-12 * (std::fabs(s) * Y + (std::fabs(g0) + 1.0) / std::fabs(gx) + X + 1.0);
            if (!(tol < 0.25) || !std::isfinite(s) || !std::isfinite(c)) continue;
            cuts_[n_++] = {s, gx > 0.0 ? c + tol : c - tol, gx > 0.0};
        }
        // the irradiance as the span evaluates it is monotonic along rows and columns, so it
        // is >= 0 over the box where it is at its corners; else each row is checked
        rho_ok_ = n_ > 0 && at_least_zero(rho, y0 + 0.5, x_lo, x_hi) &&
                  at_least_zero(rho, y1 + 0.5, x_lo, x_hi);
    }
    // Row py's span x0..x1 narrowed, where the irradiance rho as the span evaluates it is
    // >= 0 all along it: over the box, or at the row's ends (it is monotonic along the row).
    void narrow(double py, const PlaneD& rho, int* x0, int* x1) const {
        if (n_ == 0 || !(rho_ok_ || at_least_zero(rho, py, *x0, *x1))) return;
        for (int k = 0; k < n_; ++k) {
            const Cut& cut = cuts_[k];
            const double t = std::min(std::max(cut.s * py + cut.c, lo_t_), hi_t_);
            if (cut.right) *x1 = std::min(*x1, int(std::ceil(t)) - 1);
            else *x0 = std::max(*x0, int(std::floor(t)) + 1);
        }
    }

private:
    struct Cut {
        double s, c;
        bool right;  // bounds the span from the right
    };
    // Whether rho, evaluated as the span evaluates it, is >= 0 at pixels x0 and x1 of row py.
    static bool at_least_zero(const PlaneD& rho, double py, int x0, int x1) {
        const double r0 = mul_add(rho.gy, py, rho.g0);
        return mul_add(rho.gx, x0 + 0.5, r0) >= 0.0 && mul_add(rho.gx, x1 + 0.5, r0) >= 0.0;
    }
    bool rho_ok_ = false;
    static constexpr int kMax = 4;  // (further constraints cut nothing)
    Cut cuts_[kMax];
    int n_ = 0;
    double lo_t_, hi_t_;
};

// The affine function over triangle a, b, c (counter-clockwise, inv2 = 1 / twice its area)
// with the values va, vb, vc at its corners.
inline PlaneD affine(double ax, double ay, double bx, double by, double cx, double cy,
                     double inv2, double va, double vb, double vc) {
    const double gx = ((vb - va) * (cy - ay) - (vc - va) * (by - ay)) * inv2;
    const double gy = ((vc - va) * (bx - ax) - (vb - va) * (cx - ax)) * inv2;
    return PlaneD{gx, gy, va - gx * ax - gy * ay};
}

// The irradiance along a row's span, before it is clamped at 0, at pixel x0 + i: one plane,
// v0 + dv i.
struct OnePlane {
    float v0, dv;
#if defined(__AVX2__) && defined(__FMA__)
    __m256 lanes(__m256 i) const {
        return _mm256_fmadd_ps(_mm256_set1_ps(dv), i, _mm256_set1_ps(v0));
    }
#endif
    float at(float i) const { return mul_add(dv, i, v0); }
};

// As OnePlane across two triangles, each pixel taking the plane of the side of their common
// edge it lies on: side(i) = s0 + ds i > 0 takes the first, v0 + dv i, else u0 + du i.
struct TwoPlanes {
    float v0, dv, u0, du, s0, ds;
#if defined(__AVX2__) && defined(__FMA__)
    __m256 lanes(__m256 i) const {
        const __m256 on_first = _mm256_cmp_ps(_mm256_fmadd_ps(_mm256_set1_ps(ds), i, _mm256_set1_ps(s0)),
                                              _mm256_setzero_ps(), _CMP_GT_OQ);
        return _mm256_blendv_ps(_mm256_fmadd_ps(_mm256_set1_ps(du), i, _mm256_set1_ps(u0)),
                                _mm256_fmadd_ps(_mm256_set1_ps(dv), i, _mm256_set1_ps(v0)),
                                on_first);
    }
#endif
    float at(float i) const { return mul_add(ds, i, s0) > 0.0f ? mul_add(dv, i, v0) : mul_add(du, i, u0); }
};

// plane c [x] += m(x - x0) w[c] for x0 <= x <= x1 and c < 3, m(i) = max(0, ramp(i)): the
// irradiance (OnePlane or TwoPlanes) along a span, in float, into the three colour planes of
// a row (r, g, b: the rows' first pixels). With AVX2, in aligned blocks of 8 whose lanes
// outside the span add zero, which leaves a value as it was (layer values are never -0):
// rows must start on 32-byte boundaries and be followed by padding to the next multiple of
// 8 floats.
template <typename Ramp>
inline void add_ramp(float* __restrict r, float* __restrict g, float* __restrict b, int x0,
                     int x1, const Ramp& ramp, const float* w) {
#if defined(__AVX2__) && defined(__FMA__)
    const __m256 zero = _mm256_setzero_ps();
    const __m256 wr = _mm256_set1_ps(w[0]), wg = _mm256_set1_ps(w[1]), wb = _mm256_set1_ps(w[2]);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i first = _mm256_set1_epi32(x0), end = _mm256_set1_epi32(x1 + 1);
    for (int x = x0 & ~7; x <= x1; x += 8) {
        const __m256i px = _mm256_add_epi32(_mm256_set1_epi32(x), lane);
        const __m256 in = _mm256_castsi256_ps(
            _mm256_andnot_si256(_mm256_cmpgt_epi32(first, px), _mm256_cmpgt_epi32(end, px)));
        const __m256 v = ramp.lanes(_mm256_cvtepi32_ps(_mm256_sub_epi32(px, first)));
        // max(v, 0) is 0 for a NaN, as std::max(0.0f, v)
        const __m256 m = _mm256_and_ps(_mm256_max_ps(v, zero), in);
        _mm256_store_ps(r + x, _mm256_fmadd_ps(m, wr, _mm256_load_ps(r + x)));
        _mm256_store_ps(g + x, _mm256_fmadd_ps(m, wg, _mm256_load_ps(g + x)));
        _mm256_store_ps(b + x, _mm256_fmadd_ps(m, wb, _mm256_load_ps(b + x)));
    }
#else
    for (int x = x0; x <= x1; ++x) {
        const float m = std::max(0.0f, ramp.at(float(x - x0)));
        r[x] = mul_add(m, w[0], r[x]);
        g[x] = mul_add(m, w[1], g[x]);
        b[x] = mul_add(m, w[2], b[x]);
    }
#endif
}

}  // namespace detail

// One job's vertex attributes (arrays indexed by vertex number), as the quadtree made them.
struct JobVertices {
    const int* lx = nullptr;  // lattice coordinates
    const int* ly = nullptr;
    double step_mm = 0.0;     // lattice step
    // image pixel coordinates, irradiance shape, power weight (Lambert cosine times the
    // angle-dependent reflectance), finite outputs
    const double* fx = nullptr;
    const double* fy = nullptr;
    const double* rho = nullptr;
    const double* cos = nullptr;
    const char* ok = nullptr;
    const double* cons = nullptr;  // n_cons constraint values per vertex
    int n_cons = 0;
    const double* iris = nullptr;  // with an iris texture: n_iris (x, y) per vertex
    int n_iris = 0;
};

// Rasterises triangles of one (job, emitter) into its layer, counting into the job's counters.
class TriangleRaster {
public:
    TriangleRaster(const Context& cx, const JobVertices& v, double weight, bool jacobian,
                   LayerTarget& target, JobCounters& count)
        : cx_(cx), v_(v), weight_(weight), jacobian_(jacobian), target_(target), count_(count) {}
    // The triangle of vertices a, b, c (either orientation).
    void operator()(int a, int b, int c);
    // The triangles (r0, r1, r2) and (r0, r2, r3) of a leaf cell without finer neighbours
    // (its corners in ring order), rasterised together where they can, in two steps so that
    // a leaf's wavelengths can take its rows band by band (see Rasteriser::rasterise):
    // start_quad draws the triangles one by one where they cannot be drawn together (false),
    // or sets the quad up (true) for quad_rows, which draws its rows ya..yb; its rows are
    // quad_y0()..quad_y1().
    bool start_quad(int r0, int r1, int r2, int r3);
    void quad_rows(int ya, int yb);
    int quad_y0() const { return quad_.y0; }
    int quad_y1() const { return quad_.y1; }

private:
    // A quad set up for its rows: its triangles' irradiance planes, the diagonal between them
    // and the row spans of its four sides.
    struct QuadSetup {
        detail::PlaneD rho1{}, rho2{};
        detail::Edge diagonal;
        detail::RowSpans spans;
        int y0 = 0, y1 = -1;
    };
    double energy(int a, int b, int c) const;
    detail::PlaneD irradiance(int a, int b, int c, double area2, double energy) const;
    bool set_up_quad(int r0, int r1, int r2, int r3);
    // A span's pixels x0 .. x0 + n - 1 of row y (centre py): the colour planes from x0 on,
    // the weights, and the irradiance r0 + rx px at pixel centre px.
    struct SpanRow {
        float *r, *g, *b;
        const float* w;
        int n;
        double py, px0, r0, rx;
    };
    void span(int y, int x0, int x1, const double* rho, int n_active, const double* active,
              const double* iris) const;
    void span_pixels(const SpanRow& row, int n_active, const double* active,
                     const double* iris) const;
    const Context& cx_;
    const JobVertices& v_;
    double weight_;
    bool jacobian_;
    LayerTarget& target_;
    JobCounters& count_;
    QuadSetup quad_;
};

inline void TriangleRaster::operator()(int a, int b, int c) {
    const JobVertices& v = v_;
    if (!v.ok[a] || !v.ok[b] || !v.ok[c]) return;
    const Plan& p = cx_.plan;
    JobCounters& count = count_;
    // image triangle, oriented counter-clockwise in image coordinates
    double ax = v.fx[a], ay = v.fy[a], bx = v.fx[b], by = v.fy[b], cxv = v.fx[c], cy = v.fy[c];
    double area2 = (bx - ax) * (cy - ay) - (by - ay) * (cxv - ax);
    int ib = b, ic = c;
    if (area2 < 0) {
        std::swap(bx, cxv);
        std::swap(by, cy);
        std::swap(ib, ic);
        area2 = -area2;
    }
    const double area = 0.5 * area2;
    ++count.triangles;
    // constraints: signed distances in pixels, planes d(x, y) = gx x + gy y + g0
    using detail::PlaneD;
    PlaneD active[kMaxRims + 8 * 64 + 2];
    int n_active = 0;
    const double* ca = &v.cons[size_t(a) * v.n_cons];
    const double* cb = &v.cons[size_t(ib) * v.n_cons];
    const double* cc = &v.cons[size_t(ic) * v.n_cons];
    if (area < p.raster.splat_area_px || area2 <= 0.0) {
        // the part of the pupil triangle inside every constraint (each affine over it)
        double inside = 1.0;
        for (int k = 0; k < v.n_cons && inside > 0.0; ++k)
            inside = std::min(inside, detail::inside_fraction(ca[k], cb[k], cc[k]));
        if (inside <= 0.0) return;
        for (int k = 0; k < v.n_iris; ++k) {
            const double* pa = &v.iris[(size_t(a) * v.n_iris + k) * 2];
            const double* pb = &v.iris[(size_t(b) * v.n_iris + k) * 2];
            const double* pc = &v.iris[(size_t(c) * v.n_iris + k) * 2];
            inside *= cx_.aperture.transmission((pa[0] + pb[0] + pc[0]) / 3.0,
                                               (pa[1] + pb[1] + pc[1]) / 3.0);
        }
        ++count.splats;
        target_.splat((ax + bx + cxv) / 3.0, (ay + by + cy) / 3.0, energy(a, b, c) * inside);
        return;
    }
    const double inv2 = 1.0 / area2;
    auto plane = [&](double va, double vb, double vc) {  // affine interpolation over the triangle
        return detail::affine(ax, ay, bx, by, cxv, cy, inv2, va, vb, vc);
    };
    // A constraint whose distance (value / gradient, in pixels) stays at or beyond 0.5 over
    // the triangle leaves every pixel fully outside, at or below -0.5 fully inside (an
    // affine function takes its extremes at the corners): decided on squares, without a
    // root or a division; only an edge that crosses becomes a per-pixel plane. Most are
    // decided first without their gradient: an affine function's gradient is at most its
    // range over the triangle's least width (area2 / longest side), so the bound (with 1 %
    // to spare for rounding) settles every constraint far from its edge, in one pass that
    // vectorises; the rest take the exact test below, in order.
    const double l2 = std::max({(bx - ax) * (bx - ax) + (by - ay) * (by - ay),
                                (cxv - bx) * (cxv - bx) + (cy - by) * (cy - by),
                                (ax - cxv) * (ax - cxv) + (ay - cy) * (ay - cy)});
    const double q = 0.2525 * l2 * inv2 * inv2;  // 1.01 / 4 x (longest side / area2)^2
    int64_t undecided[kMaxRims + 8 * 64 + 2];  // (as wide as a double: the loop vectorises)
    int64_t excluded = 0, any = 0;
    for (int k = 0; k < v.n_cons; ++k) {
        const double va = ca[k], vb = cb[k], vc = cc[k];
        const double lo = std::min(std::min(va, vb), vc), hi = std::max(std::max(va, vb), vc);
        const double bound = q * (hi - lo) * (hi - lo);  // >= g2 / 4, g2 the squared gradient
        excluded |= int64_t(lo > 0.0) & int64_t(lo * lo >= bound);
        undecided[k] = int64_t(!(hi <= 0.0)) | int64_t(!(hi * hi >= bound));
        any |= undecided[k];
    }
    if (excluded) return;  // the whole triangle is outside
    for (int k = 0; k < v.n_cons && any; ++k) {
        if (!undecided[k]) continue;
        const double va = ca[k], vb = cb[k], vc = cc[k];
        const double lo = std::min({va, vb, vc}), hi = std::max({va, vb, vc});
        const double gx = ((vb - va) * (cy - ay) - (vc - va) * (by - ay)) * inv2;
        const double gy = ((vc - va) * (bx - ax) - (vb - va) * (cxv - ax)) * inv2;
        const double g2 = gx * gx + gy * gy;
        if (lo > 0.0 && lo * lo >= 0.25 * g2) return;  // the whole triangle is outside
        if (hi <= 0.0 && hi * hi >= 0.25 * g2) continue;  // inside everywhere: no edge here
        if (!(g2 > 0.0)) continue;
        const double ig = 1.0 / std::sqrt(g2);
        active[n_active++] = {gx * ig, gy * ig, (va - gx * ax - gy * ay) * ig};
    }
    // (the power only now: a quarter of the triangles end above, wholly outside)
    const PlaneD rho = irradiance(a, ib, ic, area2, energy(a, b, c));
    PlaneD iris[2 * kMaxStops];  // the iris points' coordinates over the triangle
    for (int k = 0; k < 2 * v.n_iris; ++k)
        iris[k] = plane(v.iris[size_t(a) * 2 * v.n_iris + k], v.iris[size_t(ib) * 2 * v.n_iris + k],
                        v.iris[size_t(ic) * 2 * v.n_iris + k]);
    // pixel centres inside, top-left rule; each row's span from the edge functions
    const int W = p.grid.width, H = p.grid.height;
    const int y0 = std::max(0, int(std::floor(std::min({ay, by, cy}) - 0.5)));
    const int y1 = std::min(H - 1, int(std::ceil(std::max({ay, by, cy}) - 0.5)));
    const double xmin = std::min({ax, bx, cxv}), xmax = std::max({ax, bx, cxv});
    if (y0 > y1 || xmax < 0.0 || xmin > W || H <= 0) return;
    const detail::Edge edges[3] = {{bx, by, cxv, cy}, {cxv, cy, ax, ay}, {ax, ay, bx, by}};
    const int x_lo = int(std::max(0.0, std::floor(xmin - 0.5)));
    const int x_hi = int(std::min(W - 1.0, std::ceil(xmax - 0.5)));
    const detail::RowSpans spans(edges, 3, x_lo, x_hi, y0, y1);
    const detail::OutsideCut cut(active, n_active, rho, x_lo, x_hi, y0, y1);
    target_.open_rows(y0, y1);
    long pixels = 0;
    const bool plain = n_active == 0 && v.n_iris == 0;  // inside every constraint
    constexpr int kRows = 32;  // rows whose spans are found together
    int x0s[kRows], x1s[kRows];
    for (int y = y0; y <= y1; y += kRows) {
        const int n = std::min(kRows, y1 - y + 1);
        spans.rows(y, n, x0s, x1s);
        for (int i = 0; i < n; ++i) {
            const int x0 = x0s[i], x1 = x1s[i];
            if (x0 > x1) continue;
            if (plain) {  // the plane alone, in float
                const double r0 = rho.gy * (y + i + 0.5) + rho.g0;
                const detail::OnePlane ramp{float(rho.gx * (x0 + 0.5) + r0), float(rho.gx)};
                detail::add_ramp(target_.row(0, y + i), target_.row(1, y + i),
                                 target_.row(2, y + i), x0, x1, ramp, target_.weights());
            } else {
                int lo = x0, hi = x1;
                cut.narrow(y + i + 0.5, rho, &lo, &hi);
                if (lo <= hi) span(y + i, lo, hi, &rho.gx, n_active, &active[0].gx, &iris[0].gx);
            }
            pixels += x1 - x0 + 1;
        }
    }
    count.pixels += pixels;
}

// The power through the pupil triangle a, b, c (exact: lattice coordinates).
inline double TriangleRaster::energy(int a, int b, int c) const {
    const JobVertices& v = v_;
    const double ux = (v.lx[b] - v.lx[a]) * v.step_mm, uy = (v.ly[b] - v.ly[a]) * v.step_mm;
    const double vx = (v.lx[c] - v.lx[a]) * v.step_mm, vy = (v.ly[c] - v.ly[a]) * v.step_mm;
    const double pupil_area = 0.5 * std::fabs(ux * vy - uy * vx);
    return weight_ * pupil_area / cx_.plan.aperture_area * (v.cos[a] + v.cos[b] + v.cos[c]) / 3.0;
}

// The irradiance plane over the image triangle a, b, c (counter-clockwise, twice its area
// area2 > 0): the vertices' irradiance shapes interpolated (flat without Jacobian outputs),
// scaled so that the triangle deposits `energy` over its area.
inline detail::PlaneD TriangleRaster::irradiance(int a, int b, int c, double area2,
                                                 double energy) const {
    const JobVertices& v = v_;
    double sa = v.rho[a], sb = v.rho[b], sc = v.rho[c];
    const double mean = (sa + sb + sc) / 3.0;
    if (!jacobian_ || !(mean > 0.0) || !std::isfinite(mean)) sa = sb = sc = 1.0;
    const double scale = energy / (0.5 * area2 * (sa + sb + sc) / 3.0);
    return detail::affine(v.fx[a], v.fy[a], v.fx[b], v.fy[b], v.fx[c], v.fy[c], 1.0 / area2,
                          sa * scale, sb * scale, sc * scale);
}

inline bool TriangleRaster::start_quad(int r0, int r1, int r2, int r3) {
    const JobVertices& v = v_;
    if (v.n_iris == 0 && v.ok[r0] && v.ok[r1] && v.ok[r2] && v.ok[r3] &&
        set_up_quad(r0, r1, r2, r3))
        return true;
    (*this)(r0, r1, r2);
    (*this)(r0, r2, r3);
    return false;
}

// Sets up the quad's two triangles to be drawn in one pass, where its image is strictly
// convex, both triangles are drawn (not splatted) and every constraint leaves all of it
// inside (or one leaves all of it outside: then it has no rows): one set of row spans over
// the quad's four sides, each pixel taking the irradiance plane of the triangle on its side
// of the diagonal (the planes agree there to within the triangles' difference in mean
// irradiance, so where a pixel centre on the diagonal goes changes nothing visible). The
// outer sides are the triangles' sides, so the pixels covered are theirs. False, having
// drawn nothing, where that does not hold.
inline bool TriangleRaster::set_up_quad(int r0, int r1, int r2, int r3) {
    using detail::PlaneD;
    const JobVertices& v = v_;
    const Plan& p = cx_.plan;
    int q[4] = {r0, r1, r2, r3};
    double x[4], y[4];
    for (int k = 0; k < 4; ++k) {
        x[k] = v.fx[q[k]];
        y[k] = v.fy[q[k]];
    }
    double turn[4];  // twice the signed area of the corners' turns
    for (int k = 0; k < 4; ++k) {
        const int j = (k + 1) & 3, l = (k + 2) & 3;
        turn[k] = (x[j] - x[k]) * (y[l] - y[j]) - (y[j] - y[k]) * (x[l] - x[j]);
    }
    const bool ccw = turn[0] > 0.0;
    for (int k = 0; k < 4; ++k)
        if (!(ccw ? turn[k] > 0.0 : turn[k] < 0.0)) return false;  // (also a NaN)
    const double e_012 = energy(r0, r1, r2), e_023 = energy(r0, r2, r3);
    if (!ccw) {  // counter-clockwise: r0, r3, r2, r1
        std::swap(q[1], q[3]);
        std::swap(x[1], x[3]);
        std::swap(y[1], y[3]);
    }
    // the triangles (q0, q1, q2) and (q0, q2, q3), counter-clockwise, as operator() orients them
    const double area2_1 = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
    const double area2_2 = (x[2] - x[0]) * (y[3] - y[0]) - (y[2] - y[0]) * (x[3] - x[0]);
    if (!(0.5 * area2_1 >= p.raster.splat_area_px && 0.5 * area2_2 >= p.raster.splat_area_px))
        return false;
    // Constraints decided as operator() decides them, over the quad: a constraint's range and
    // extremes over the quad bound those over each triangle, and the larger of the triangles'
    // gradient factors bounds both.
    auto sq = [&](int a, int b) { return (x[b] - x[a]) * (x[b] - x[a]) + (y[b] - y[a]) * (y[b] - y[a]); };
    const double l2_1 = std::max({sq(0, 1), sq(1, 2), sq(2, 0)});
    const double l2_2 = std::max({sq(0, 2), sq(2, 3), sq(3, 0)});
    const double f = 0.2525 * std::max(l2_1 / (area2_1 * area2_1), l2_2 / (area2_2 * area2_2));
    const double* c0 = &v.cons[size_t(q[0]) * v.n_cons];
    const double* c1 = &v.cons[size_t(q[1]) * v.n_cons];
    const double* c2 = &v.cons[size_t(q[2]) * v.n_cons];
    const double* c3 = &v.cons[size_t(q[3]) * v.n_cons];
    int64_t excluded = 0, undecided = 0;
    for (int k = 0; k < v.n_cons; ++k) {
        const double lo = std::min(std::min(c0[k], c1[k]), std::min(c2[k], c3[k]));
        const double hi = std::max(std::max(c0[k], c1[k]), std::max(c2[k], c3[k]));
        const double bound = f * (hi - lo) * (hi - lo);
        excluded |= int64_t(lo > 0.0) & int64_t(lo * lo >= bound);
        undecided |= int64_t(!(hi <= 0.0)) | int64_t(!(hi * hi >= bound));
    }
    if (!excluded && undecided) return false;
    count_.triangles += 2;
    QuadSetup& quad = quad_;
    quad.y0 = 0;
    quad.y1 = -1;  // (no rows)
    if (excluded) return true;  // the whole quad is outside
    const int W = p.grid.width, H = p.grid.height;
    const double ylo = std::min(std::min(y[0], y[1]), std::min(y[2], y[3]));
    const double yhi = std::max(std::max(y[0], y[1]), std::max(y[2], y[3]));
    const double xmin = std::min(std::min(x[0], x[1]), std::min(x[2], x[3]));
    const double xmax = std::max(std::max(x[0], x[1]), std::max(x[2], x[3]));
    const int y0 = std::max(0, int(std::floor(ylo - 0.5)));
    const int y1 = std::min(H - 1, int(std::ceil(yhi - 0.5)));
    if (y0 > y1 || xmax < 0.0 || xmin > W || H <= 0) return true;
    const detail::Edge edges[4] = {{x[0], y[0], x[1], y[1]}, {x[1], y[1], x[2], y[2]},
                                   {x[2], y[2], x[3], y[3]}, {x[3], y[3], x[0], y[0]}};
    const int x_lo = int(std::max(0.0, std::floor(xmin - 0.5)));
    const int x_hi = int(std::min(W - 1.0, std::ceil(xmax - 0.5)));
    quad.spans = detail::RowSpans(edges, 4, x_lo, x_hi, y0, y1);
    quad.diagonal = detail::Edge(x[2], y[2], x[0], y[0]);  // positive on (q0, q1, q2)'s side
    quad.rho1 = irradiance(q[0], q[1], q[2], area2_1, ccw ? e_012 : e_023);
    quad.rho2 = irradiance(q[0], q[2], q[3], area2_2, ccw ? e_023 : e_012);
    quad.y0 = y0;
    quad.y1 = y1;
    target_.open_rows(y0, y1);
    return true;
}

inline void TriangleRaster::quad_rows(int ya, int yb) {
    const QuadSetup& quad = quad_;
    const detail::PlaneD &rho1 = quad.rho1, &rho2 = quad.rho2;
    const detail::Edge& diagonal = quad.diagonal;
    const int lo = std::max(ya, quad.y0), hi = std::min(yb, quad.y1);
    long pixels = 0;
    constexpr int kRows = 32;  // rows whose spans are found together
    int x0s[kRows], x1s[kRows];
    for (int y = lo; y <= hi; y += kRows) {
        const int n = std::min(kRows, hi - y + 1);
        quad.spans.rows(y, n, x0s, x1s);
        for (int i = 0; i < n; ++i) {
            const int x0 = x0s[i], x1 = x1s[i];
            if (x0 > x1) continue;
            const double py = y + i + 0.5, px = x0 + 0.5;
            const detail::TwoPlanes ramp{
                float(rho1.gx * px + (rho1.gy * py + rho1.g0)), float(rho1.gx),
                float(rho2.gx * px + (rho2.gy * py + rho2.g0)), float(rho2.gx),
                float(diagonal.ex * px + (diagonal.ey * py + diagonal.e0)), float(diagonal.ex)};
            detail::add_ramp(target_.row(0, y + i), target_.row(1, y + i), target_.row(2, y + i),
                             x0, x1, ramp, target_.weights());
            pixels += x1 - x0 + 1;
        }
    }
    count_.pixels += pixels;
}

namespace detail {

#if defined(__AVX2__) && defined(__FMA__)
// TriangleRaster::span's pixels without an iris texture, four at a time, each lane computed
// as the scalar loop computes its pixel (the same operations, fused where it fuses); lanes
// past the span, and pixels of no irradiance, add zero (layer values are never -0): each
// plane's row must be followed by 3 writable floats. kActive > 0 fixes n_active (most spans
// cross one edge: its constants then stay in registers along the row).
template <int kActive>
inline void span_lanes(float* r, float* g, float* b, const float* w, int n, double px0,
                       double rx, double r0, double py, int n_active, const double* active) {
    if (kActive > 0) n_active = kActive;
    double c[kActive > 0 ? kActive : kMaxRims + 8 * 64 + 2];  // each distance at x = 0
    for (int k = 0; k < n_active; ++k) c[k] = mul_add(active[3 * k + 1], py, active[3 * k + 2]);
    const __m128 wr = _mm_set1_ps(w[0]), wg = _mm_set1_ps(w[1]), wb = _mm_set1_ps(w[2]);
    const __m256d zero = _mm256_setzero_pd(), half = _mm256_set1_pd(0.5);
    const __m256d one = _mm256_set1_pd(1.0), lane = _mm256_setr_pd(0.0, 1.0, 2.0, 3.0);
    const __m256d end = _mm256_set1_pd(double(n));
    for (int i = 0; i < n; i += 4) {
        const __m256d at = _mm256_add_pd(_mm256_set1_pd(double(i)), lane);  // (exact)
        const __m256d px = _mm256_add_pd(_mm256_set1_pd(px0), at);
        __m256d d = _mm256_set1_pd(-0.5);
        for (int k = 0; k < n_active; ++k)  // max(d, distance): d unless the distance is larger
            d = _mm256_max_pd(_mm256_fmadd_pd(_mm256_set1_pd(active[3 * k]), px,
                                              _mm256_set1_pd(c[k])), d);
        const __m256d cover = _mm256_min_pd(_mm256_sub_pd(half, d), one);  // min(1, 0.5 - d)
        const __m256d v = _mm256_mul_pd(
            _mm256_fmadd_pd(_mm256_set1_pd(rx), px, _mm256_set1_pd(r0)), cover);
        // the scalar loop skips v <= 0 (and adds a NaN)
        const __m256d add = _mm256_and_pd(_mm256_cmp_pd(v, zero, _CMP_NLE_UQ),
                                          _mm256_cmp_pd(at, end, _CMP_LT_OQ));
        const __m128 f = _mm256_cvtpd_ps(_mm256_and_pd(v, add));
        _mm_storeu_ps(r + i, _mm_fmadd_ps(f, wr, _mm_loadu_ps(r + i)));
        _mm_storeu_ps(g + i, _mm_fmadd_ps(f, wg, _mm_loadu_ps(g + i)));
        _mm_storeu_ps(b + i, _mm_fmadd_ps(f, wb, _mm_loadu_ps(b + i)));
    }
}
#endif

}  // namespace detail

// Add the triangle's irradiance x coverage at pixels x0..x1 of row y where some
// constraint's edge crosses the triangle or an iris texture applies: planes are (gx, gy, g0)
// triples.
inline void TriangleRaster::span(int y, int x0, int x1, const double* rho, int n_active,
                                 const double* active, const double* iris) const {
    const double py = y + 0.5, px0 = x0 + 0.5, r0 = detail::mul_add(rho[1], py, rho[2]);
    float* r = target_.row(0, y) + x0;  // pixel x at r[x - x0]
    float* g = target_.row(1, y) + x0;
    float* b = target_.row(2, y) + x0;
    const int n = x1 - x0 + 1;
#if defined(__AVX2__) && defined(__FMA__)
    // (the row's values passed as they are: a SpanRow built here in memory stalled this path)
    if (v_.n_iris == 0) {
        if (n_active == 1)
            return detail::span_lanes<1>(r, g, b, target_.weights(), n, px0, rho[0], r0, py, 1,
                                         active);
        return detail::span_lanes<0>(r, g, b, target_.weights(), n, px0, rho[0], r0, py,
                                     n_active, active);
    }
#endif
    span_pixels({r, g, b, target_.weights(), n, py, px0, r0, rho[0]}, n_active, active, iris);
}

// TriangleRaster::span pixel by pixel (with an iris texture, or without AVX2).
inline void TriangleRaster::span_pixels(const SpanRow& row, int n_active, const double* active,
                                        const double* iris) const {
    using detail::mul_add;
    float *r = row.r, *g = row.g, *b = row.b;
    const float* w = row.w;
    const int n = row.n;
    const double py = row.py, px0 = row.px0, r0 = row.r0, rx = row.rx;
    double c[kMaxRims + 8 * 64 + 2];  // each active distance at x = 0 of this row
    for (int k = 0; k < n_active; ++k) c[k] = mul_add(active[3 * k + 1], py, active[3 * k + 2]);
    for (int i = 0; i < n; ++i) {
        const double px = px0 + i;
        double d = -0.5;
        for (int k = 0; k < n_active; ++k) d = std::max(d, mul_add(active[3 * k], px, c[k]));
        double v = mul_add(rx, px, r0) * std::min(1.0, 0.5 - d);
        if (v <= 0.0) continue;
        for (int k = 0; k < v_.n_iris; ++k)
            v *= cx_.aperture.transmission(iris[6 * k] * px + iris[6 * k + 1] * py + iris[6 * k + 2],
                                          iris[6 * k + 3] * px + iris[6 * k + 4] * py +
                                              iris[6 * k + 5]);
        const float f = float(v);
        r[i] = mul_add(f, w[0], r[i]);
        g[i] = mul_add(f, w[1], g[i]);
        b[i] = mul_add(f, w[2], b[i]);
    }
}

}  // namespace flaregen_render
