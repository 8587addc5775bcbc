// One triangle of the raster method into a job's mono tile. Plain C++.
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

// Rasterises triangles of one (job, emitter) into its tile, counting into the job's counters.
class TriangleRaster {
public:
    TriangleRaster(const Context& cx, const JobVertices& v, double weight, bool jacobian,
                   MonoTile& tile, JobCounters& count)
        : cx_(cx), v_(v), weight_(weight), jacobian_(jacobian), tile_(tile), count_(count) {}
    // The triangle of vertices a, b, c (either orientation).
    void operator()(int a, int b, int c);

private:
    void span(float* row, int ox, int x0, int x1, double py, const double* rho, int n_active,
              const double* active, const double* iris) const;
    const Context& cx_;
    const JobVertices& v_;
    double weight_;
    bool jacobian_;
    MonoTile& tile_;
    JobCounters& count_;
};

inline void TriangleRaster::operator()(int a, int b, int c) {
    const JobVertices& v = v_;
    if (!v.ok[a] || !v.ok[b] || !v.ok[c]) return;
    const Plan& p = cx_.plan;
    JobCounters& count = count_;
    const double weight = weight_;
    // power through the pupil triangle (exact: lattice coordinates)
    const double ux = (v.lx[b] - v.lx[a]) * v.step_mm, uy = (v.ly[b] - v.ly[a]) * v.step_mm;
    const double vx = (v.lx[c] - v.lx[a]) * v.step_mm, vy = (v.ly[c] - v.ly[a]) * v.step_mm;
    const double pupil_area = 0.5 * std::fabs(ux * vy - uy * vx);
    double ra = v.rho[a], rb = v.rho[b], rc = v.rho[c];
    const double energy = weight * pupil_area / p.aperture_area * (v.cos[a] + v.cos[b] + v.cos[c]) / 3.0;
    // image triangle, oriented counter-clockwise in image coordinates
    double ax = v.fx[a], ay = v.fy[a], bx = v.fx[b], by = v.fy[b], cxv = v.fx[c], cy = v.fy[c];
    double area2 = (bx - ax) * (cy - ay) - (by - ay) * (cxv - ax);
    int ib = b, ic = c;
    if (area2 < 0) {
        std::swap(bx, cxv);
        std::swap(by, cy);
        std::swap(ib, ic);
        std::swap(rb, rc);
        area2 = -area2;
    }
    const double area = 0.5 * area2;
    ++count.triangles;
    // constraints: signed distances in pixels, planes d(x, y) = gx x + gy y + g0
    struct PlaneD {
        double gx, gy, g0;
    };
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
        tile_.splat((ax + bx + cxv) / 3.0, (ay + by + cy) / 3.0, energy * inside, &count.outside);
        return;
    }
    const double inv2 = 1.0 / area2;
    auto plane = [&](double va, double vb, double vc) {  // affine interpolation over the triangle
        const double gx = ((vb - va) * (cy - ay) - (vc - va) * (by - ay)) * inv2;
        const double gy = ((vc - va) * (bx - ax) - (vb - va) * (cxv - ax)) * inv2;
        return PlaneD{gx, gy, va - gx * ax - gy * ay};
    };
    // A constraint whose distance (value / gradient, in pixels) stays at or beyond 0.5 over
    // the triangle leaves every pixel fully outside, at or below -0.5 fully inside (an
    // affine function takes its extremes at the corners): decided on squares, without a
    // root or a division; only an edge that crosses becomes a per-pixel plane.
    for (int k = 0; k < v.n_cons; ++k) {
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
    // irradiance plane, scaled so that the triangle deposits `energy` over its area
    double sa = ra, sb = rb, sc = rc;
    const double mean = (sa + sb + sc) / 3.0;
    if (!jacobian_ || !(mean > 0.0) || !std::isfinite(mean)) sa = sb = sc = 1.0;
    const double scale = energy / (area * (sa + sb + sc) / 3.0);
    const PlaneD rho = plane(sa * scale, sb * scale, sc * scale);
    PlaneD iris[2 * kMaxStops];  // the iris points' coordinates over the triangle
    for (int k = 0; k < 2 * v.n_iris; ++k)
        iris[k] = plane(v.iris[size_t(a) * 2 * v.n_iris + k], v.iris[size_t(ib) * 2 * v.n_iris + k],
                        v.iris[size_t(ic) * 2 * v.n_iris + k]);
    // pixel centres inside, top-left rule; each row's span from the edge functions
    const int W = p.grid.width, H = p.grid.height;
    const int y0 = std::max(tile_.y0(), int(std::floor(std::min({ay, by, cy}) - 0.5)));
    const int y1 = std::min(tile_.y1(), int(std::ceil(std::max({ay, by, cy}) - 0.5)));
    const double xmin = std::min({ax, bx, cxv}), xmax = std::max({ax, bx, cxv});
    if (y0 > y1 || xmax < 0.0 || xmin > W || H <= 0) return;
    struct Edge {
        double ex, ey, e0, inv_ex;
        bool top_left;
        bool inside(double px, double py) const {
            const double w = ex * px + ey * py + e0;
            return w > 0 || (w == 0 && top_left);
        }
    };
    auto edge = [](double px, double py, double qx, double qy) {
        // inside is where (q - p) x (P - p) > 0, the third vertex's side (area2 > 0)
        const double ex = -(qy - py), ey = (qx - px);
        const bool top_left = (qy == py && qx < px) || (qy > py);
        return Edge{ex, ey, -(ex * px + ey * py), ex != 0.0 ? 1.0 / ex : 0.0, top_left};
    };
    const Edge edges[3] = {edge(bx, by, cxv, cy), edge(cxv, cy, ax, ay), edge(ax, ay, bx, by)};
    const double x_lo = std::max(double(tile_.x0()), std::floor(xmin - 0.5));
    const double x_hi = std::min(double(tile_.x1()), std::ceil(xmax - 0.5));
    // edges that bound a row's span from the left (their function grows with x) and from the
    // right: a pixel between the span's ends is inside both kinds when the ends are
    const Edge* left[3];
    const Edge* right[3];
    int n_left = 0, n_right = 0;
    for (const Edge& e : edges) {
        if (e.ex > 0) left[n_left++] = &e;
        else if (e.ex < 0) right[n_right++] = &e;
    }
    long pixels = 0;
    for (int y = y0; y <= y1; ++y) {
        const double py = y + 0.5;
        // the span of x where every edge function is >= 0 (then exact tests at its ends)
        double lo = x_lo, hi = x_hi;
        for (const Edge& e : edges) {
            const double c = e.ey * py + e.e0;  // e(x) = ex * x + c
            if (e.ex > 0) lo = std::max(lo, std::floor(-c * e.inv_ex - 0.5));
            else if (e.ex < 0) hi = std::min(hi, std::ceil(-c * e.inv_ex - 0.5));
            else if (c < 0 || (c == 0 && !e.top_left)) hi = -1;
        }
        int x0 = int(lo), x1 = int(hi);
        auto in = [&](const Edge* const* side, int n, int x) {
            const double px = x + 0.5;
            for (int k = 0; k < n; ++k)
                if (!side[k]->inside(px, py)) return false;
            return true;
        };
        while (x0 <= x1 && !in(left, n_left, x0)) ++x0;
        while (x1 >= x0 && !in(right, n_right, x1)) --x1;
        if (x0 > x1) continue;
        span(tile_.row(y), tile_.x0(), x0, x1, py, &rho.gx, n_active, &active[0].gx,
             &iris[0].gx);
        tile_.touch(y, x0, x1);
        pixels += x1 - x0 + 1;
    }
    count.pixels += pixels;
}

// Add the triangle's irradiance x coverage at pixels x0..x1 of a row (centre py) to `row`
// (pixel x at row[x - ox]): planes are (gx, gy, g0) triples.
inline void TriangleRaster::span(float* row, int ox, int x0, int x1, double py,
                                 const double* rho, int n_active, const double* active,
                                 const double* iris) const {
    const double r0 = rho[1] * py + rho[2], rx = rho[0];
    row -= ox - x0;  // pixel x at row[x - x0]
    const int n = x1 - x0 + 1;
    const double px0 = x0 + 0.5;
    if (n_active == 0 && v_.n_iris == 0) {  // inside every constraint: the plane alone (float)
        const float v0 = float(rx * px0 + r0), dv = float(rx);
        for (int i = 0; i < n; ++i) row[i] += std::max(0.0f, v0 + dv * float(i));
        return;
    }
    double c[kMaxRims + 8 * 64 + 2];  // each active distance at x = 0 of this row
    for (int k = 0; k < n_active; ++k) c[k] = active[3 * k + 1] * py + active[3 * k + 2];
    for (int i = 0; i < n; ++i) {
        const double px = px0 + i;
        double d = -0.5;
        for (int k = 0; k < n_active; ++k) d = std::max(d, active[3 * k] * px + c[k]);
        double v = (rx * px + r0) * std::min(1.0, 0.5 - d);
        if (v <= 0.0) continue;
        for (int k = 0; k < v_.n_iris; ++k)
            v *= cx_.aperture.transmission(iris[6 * k] * px + iris[6 * k + 1] * py + iris[6 * k + 2],
                                          iris[6 * k + 3] * px + iris[6 * k + 4] * py +
                                              iris[6 * k + 5]);
        row[i] += float(v);
    }
}

}  // namespace flaregen_render
