// The exact ray tracer as a render evaluator: every ray of a packet traced through its path's
// spherical surfaces in double precision, on the renderer's own threads. Plain C++.
//
// The same ray equations as flaregen/trace.py (surfaces c |q|^2 - 2 q_z = 0 through their
// vertex, the intersection root continuous with the flat case, the vector laws of refraction
// and reflection), written for a scalar type that carries the derivatives by the entrance
// position (x, y) along (forward-mode automatic differentiation), so the Jacobian outputs are
// exact derivatives, not differences. A ray that misses a sphere, is totally internally
// reflected or ends travelling backwards gives NaN outputs; rims are not clipped here (their
// squared hit radii are outputs, and the renderer clips with them, as with a kernel).
#pragma once

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include "fg_eval.hpp"

namespace flaregen_render {

// A value with its derivatives by the entrance position (x, y).
struct Dual {
    double v = 0.0, dx = 0.0, dy = 0.0;
};
inline Dual operator+(Dual a, Dual b) { return {a.v + b.v, a.dx + b.dx, a.dy + b.dy}; }
inline Dual operator-(Dual a, Dual b) { return {a.v - b.v, a.dx - b.dx, a.dy - b.dy}; }
inline Dual operator*(Dual a, Dual b) {
    return {a.v * b.v, a.dx * b.v + a.v * b.dx, a.dy * b.v + a.v * b.dy};
}
inline Dual operator*(double s, Dual a) { return {s * a.v, s * a.dx, s * a.dy}; }
inline Dual operator/(Dual a, Dual b) {
    const double q = a.v / b.v;
    return {q, (a.dx - q * b.dx) / b.v, (a.dy - q * b.dy) / b.v};
}
inline Dual sqrt(Dual a) {
    const double s = std::sqrt(a.v);
    return {s, 0.5 * a.dx / s, 0.5 * a.dy / s};
}

struct ExactSurface {
    double curvature = 0.0, vertex_z = 0.0;
};

// One meeting of a path with a surface and what the job outputs there (-1: nothing).
struct ExactEvent {
    int surface = 0;
    bool reflect = false;
    double eta = 1.0;     // n_in / n_out at the job's wavelength (refraction only)
    int stop_col = -1;    // output column of the stop crossing's x (y follows)
    int rim_col = -1;     // output column of the squared hit radius
    int cos_col = -1;     // output column of the incidence cosine
};

struct ExactPath {
    std::vector<ExactEvent> events;
    int n_outputs = 0;
    int jac_col = -1;  // first of the 4 Jacobian columns, or -1
};

struct ExactLens {
    std::vector<ExactSurface> surfaces;
    double sensor_z = 0.0;
    std::vector<ExactPath> jobs;  // per render job (kernel -1)
};

class ExactEvaluator : public Evaluator {
public:
    ExactEvaluator(const ExactLens& lens, int job) : lens_(lens), path_(lens.jobs.at(job)) {}

    void eval(float* const* in, float* const* out, long n) override {
        for (long r = 0; r < n; ++r) trace(in, out, r);
    }

private:
    const ExactLens& lens_;
    const ExactPath& path_;

    void fail(float* const* out, long r) const {
        for (int o = 0; o < path_.n_outputs; ++o)
            out[o][r] = std::numeric_limits<float>::quiet_NaN();
    }

    void trace(float* const* in, float* const* out, long r) const {
        Dual px{in[0][r], 1.0, 0.0}, py{in[1][r], 0.0, 1.0}, pz{};
        Dual dx{in[2][r]}, dy{in[3][r]};
        const double s2 = dx.v * dx.v + dy.v * dy.v;
        if (!(s2 < 1.0) || !std::isfinite(px.v) || !std::isfinite(py.v)) return fail(out, r);
        Dual dz{std::sqrt(1.0 - s2)};
        for (const ExactEvent& ev : path_.events) {
            const ExactSurface& s = lens_.surfaces[ev.surface];
            const double c = s.curvature, sign = dz.v > 0.0 ? 1.0 : dz.v < 0.0 ? -1.0 : 0.0;
            const Dual qz = pz - Dual{s.vertex_z};
            const Dual b = c * (px * dx + py * dy + qz * dz) - dz;
            const Dual cc = c * (px * px + py * py + qz * qz) - 2.0 * qz;
            const Dual disc = b * b - c * cc;
            if (!(disc.v >= 0.0)) return fail(out, r);
            const Dual t = Dual{} - cc / (b - sign * sqrt(disc));
            if (!std::isfinite(t.v)) return fail(out, r);
            px = px + t * dx;
            py = py + t * dy;
            const Dual hz = qz + t * dz;
            pz = hz + Dual{s.vertex_z};
            if (ev.stop_col >= 0) {
                out[ev.stop_col][r] = float(px.v);
                out[ev.stop_col + 1][r] = float(py.v);
            }
            if (ev.rim_col >= 0) out[ev.rim_col][r] = float(px.v * px.v + py.v * py.v);
            const Dual nx = c * px, ny = c * py, nz = c * hz - Dual{1.0};
            const Dual cos_i = Dual{} - (nx * dx + ny * dy + nz * dz);
            if (ev.cos_col >= 0) out[ev.cos_col][r] = float(std::fabs(cos_i.v));
            if (ev.reflect) {
                dx = dx + 2.0 * (cos_i * nx);
                dy = dy + 2.0 * (cos_i * ny);
                dz = dz + 2.0 * (cos_i * nz);
                continue;
            }
            const double flip = cos_i.v < 0.0 ? -1.0 : 1.0, eta = ev.eta;
            const Dual ci = flip * cos_i;
            const Dual k = Dual{1.0} - (eta * eta) * (Dual{1.0} - ci * ci);
            if (!(k.v >= 0.0)) return fail(out, r);
            const Dual g = eta * ci - sqrt(k);
            dx = eta * dx + g * (flip * nx);
            dy = eta * dy + g * (flip * ny);
            dz = eta * dz + g * (flip * nz);
        }
        if (!(dz.v > 0.0)) return fail(out, r);
        const Dual t = (Dual{lens_.sensor_z} - pz) / dz;
        const Dual x = px + t * dx, y = py + t * dy;
        const double values[4] = {x.v, y.v, dx.v, dy.v};
        for (int k = 0; k < 4; ++k) {
            if (!std::isfinite(values[k])) return fail(out, r);
            out[k][r] = float(values[k]);
        }
        if (path_.jac_col >= 0) {
            out[path_.jac_col][r] = float(x.dx);
            out[path_.jac_col + 1][r] = float(x.dy);
            out[path_.jac_col + 2][r] = float(y.dx);
            out[path_.jac_col + 3][r] = float(y.dy);
        }
    }
};

}  // namespace flaregen_render
