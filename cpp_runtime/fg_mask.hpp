// Which rays pass: the sensor bounds, the N-blade iris at every stop crossing (or at the
// entrance disc when the lens has no stop), the rims that vignette the path and the domain
// disc the rays are drawn from. Plain C++.
//
// Two views of one geometry: `pass_mask` gives a branch-free 0/1 per ray of a packet (the
// splat method and the pre-pass); `Aperture::constraints` gives signed constraint values per
// ray, positive outside, whose zero sets are the iris blades, stop circle, rims and domain
// disc (the raster method interpolates them per pixel for anti-aliased edges).
//
// An iris texture (dust, scratches: a transmission in [0, 1]) covers the square around the
// iris circle, at every stop crossing (or at the entrance disc when the lens has no stop),
// row 0 along +y; `transmission` samples it bilinearly (clamped at its border), as
// flaregen/render/starburst.py's aperture_mask does for the diffraction pattern.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

#include "fg_eval.hpp"
#include "fg_plan.hpp"

namespace flaregen_render {

class Aperture {
public:
    explicit Aperture(const Plan& p)
        : grid_(p.grid), iris_(p.iris), domain_(p.domain_radius),
          texture_(p.texture.empty() ? nullptr : p.texture.data()), tw_(p.texture_w),
          th_(p.texture_h) {
        const double pi = 3.14159265358979323846;
        if (iris_.blades >= 3) {
            for (int k = 0; k < iris_.blades; ++k) {
                const double phi = iris_.rotation_rad + (2.0 * k + 1.0) * pi / iris_.blades;
                normals_.push_back({std::cos(phi), std::sin(phi)});
            }
            apothem_ = std::cos(pi / iris_.blades);
        }
    }

    // Number of constraint values `constraints` writes for a job.
    int count(const Job& job) const {
        const int per_iris = normals_.empty() ? 1 : int(normals_.size());
        const int irises = iris_.has_stop ? job.n_stops : (normals_.empty() ? 0 : 1);
        return irises * per_iris + job.n_rims + 1;  // + the domain disc
    }

    // Constraint values of rays 0..n-1 of a packet (outputs `out` of the job's kernel, inputs
    // `in`), ray r's from c[r * stride] on, in mm: n . s - apothem * radius for the blades,
    // |s| - radius for circles. (|s|^2 - radius^2, as the squares would give it, is convex
    // across its edge: interpolated linearly over a cell, it puts every point near the edge
    // too far outside, so a round stop lost 0.19 % of its light in the energy test; |s| is
    // linear across the edge and bends only along it, as the edge itself does.) One
    // constraint at a time over the rays.
    void constraints(const Job& job, const float* const* in, const float* const* out, long n,
                     double* c, int stride) const {
        int k = 0;
        auto iris = [&](const float* sx, const float* sy, double radius) {
            if (normals_.empty()) {
                put(c, stride, k++, n, [&](long r) {
                    const double x = sx[r], y = sy[r];
                    return std::sqrt(x * x + y * y) - radius;
                });
                return;
            }
            for (const auto& nv : normals_)
                put(c, stride, k++, n, [&](long r) {
                    const double x = sx[r], y = sy[r];
                    return nv[0] * x + nv[1] * y - apothem_ * radius;
                });
        };
        if (iris_.has_stop) {
            for (int s = 0; s < job.n_stops; ++s)
                iris(out[job.stop_cols[2 * s]], out[job.stop_cols[2 * s + 1]], iris_.stop_radius);
        } else if (!normals_.empty()) {
            iris(in[0], in[1], iris_.stop_radius);
        }
        // the kernel gives a rim's r^2, whose fit may dip below 0 near the axis: there it is
        // 0, inside (as pass_mask's r^2 <= rim r^2 has it; |r^2| could exceed the rim's),
        // as (q + |q|) / 2, which is max(q, 0) exactly and vectorises where std::max did not
        for (int m = 0; m < job.n_rims; ++m) {
            const float* r2 = out[job.rim_cols[m]];
            const double radius = std::sqrt(std::max(job.rim_r2[m], 0.0));
            put(c, stride, k++, n, [&](long r) {
                const double q = r2[r];
                return std::sqrt(0.5 * (q + std::fabs(q))) - radius;
            });
        }
        put(c, stride, k, n, [&](long r) {
            const double x = in[0][r], y = in[1][r];
            return std::sqrt(x * x + y * y) - domain_;
        });
    }

    // pass[r] = 1 for a ray that lands on the sensor (bounds widened by margin, mm), passes
    // the iris at every stop crossing (the polygon only when slack is 1, else a circle of the
    // stop radius times slack) and every vignetting rim (radius times slack), with finite
    // outputs; else 0 (NaN fails every comparison). Integer flags ANDed test by test: each
    // loop vectorises (float products of 0/1 did not: the compiler kept a branch per ray).
    void pass_mask(const Job& job, const Packet& pk, double margin, double slack,
                   uint32_t* __restrict pass) const {
        const long n = pk.size;
        const float* __restrict ox = pk.out[job.out_x];
        const float* __restrict oy = pk.out[job.out_y];
        const float hw = float(grid_.half_w() + margin), hh = float(grid_.half_h() + margin);
        for (long r = 0; r < n; ++r)
            pass[r] = uint32_t(std::fabs(ox[r]) <= hw) & uint32_t(std::fabs(oy[r]) <= hh);
        const bool polygon = !normals_.empty() && slack == 1.0;
        auto iris = [&](const float* __restrict sx, const float* __restrict sy, double radius) {
            const float rs = float(radius * slack), ap = float(rs * apothem_);
            if (!polygon) {
                for (long r = 0; r < n; ++r)
                    pass[r] &= uint32_t(sx[r] * sx[r] + sy[r] * sy[r] <= rs * rs);
                return;
            }
            for (const auto& nv : normals_) {
                const float a = float(nv[0]), b = float(nv[1]);
                for (long r = 0; r < n; ++r) pass[r] &= uint32_t(a * sx[r] + b * sy[r] <= ap);
            }
        };
        if (iris_.has_stop) {
            for (int s = 0; s < job.n_stops; ++s)
                iris(pk.out[job.stop_cols[2 * s]], pk.out[job.stop_cols[2 * s + 1]],
                     iris_.stop_radius);
        } else if (!normals_.empty()) {
            iris(pk.in[0], pk.in[1], iris_.stop_radius);
        }
        for (int m = 0; m < job.n_rims; ++m) {
            const float* __restrict r2 = pk.out[job.rim_cols[m]];
            const float limit = float(job.rim_r2[m] * slack * slack);
            for (long r = 0; r < n; ++r) pass[r] &= uint32_t(r2[r] <= limit);
        }
    }

    bool textured() const { return texture_ != nullptr; }

    // Iris points of ray r: (x, y) at each stop crossing, or the entrance point when the lens
    // has no stop; returns their count (at most kMaxStops).
    int iris_points(const Job& job, const float* const* in, const float* const* out, long r,
                    double* xy) const {
        if (!iris_.has_stop) {
            xy[0] = in[0][r];
            xy[1] = in[1][r];
            return 1;
        }
        for (int s = 0; s < job.n_stops; ++s) {
            xy[2 * s] = out[job.stop_cols[2 * s]][r];
            xy[2 * s + 1] = out[job.stop_cols[2 * s + 1]][r];
        }
        return job.n_stops;
    }

    // The texture's transmission at iris point (x, y) in mm (1 without a texture).
    double transmission(double x, double y) const {
        if (!texture_) return 1.0;
        const double radius = iris_.stop_radius;
        if (!(std::isfinite(x) && std::isfinite(y))) return 0.0;  // a failed ray
        const double col = std::clamp((x / radius + 1.0) * 0.5 * tw_ - 0.5, 0.0, tw_ - 1.0);
        const double row = std::clamp((1.0 - y / radius) * 0.5 * th_ - 0.5, 0.0, th_ - 1.0);
        const int c0 = std::min(int(col), tw_ - 2), r0 = std::min(int(row), th_ - 2);
        const double fc = col - c0, fr = row - r0;
        const float* t = texture_ + size_t(r0) * tw_ + c0;
        const double top = t[0] + fc * (t[1] - t[0]);
        const double bottom = t[tw_] + fc * (t[tw_ + 1] - t[tw_]);
        return top + fr * (bottom - top);
    }

    // w[r] *= the texture's transmission at every iris point of every ray of the packet.
    void apply_texture(const Job& job, const Packet& pk, float* __restrict w) const {
        if (!texture_) return;
        double xy[2 * kMaxStops];
        for (long r = 0; r < pk.size; ++r) {
            const int n = iris_points(job, pk.in.data(), pk.out.data(), r, xy);
            double t = 1.0;
            for (int k = 0; k < n; ++k) t *= transmission(xy[2 * k], xy[2 * k + 1]);
            w[r] = float(w[r] * t);
        }
    }

    bool polygon() const { return !normals_.empty(); }
    const std::vector<std::array<double, 2>>& normals() const { return normals_; }
    double apothem() const { return apothem_; }

private:
    // c[r * stride + k] = value(r) for rays r < n: computed in contiguous blocks, so that the
    // loops vectorise (square roots four at a time), then put in place.
    template <typename Value>
    static void put(double* c, int stride, int k, long n, const Value& value) {
        constexpr long kBlock = 64;
        double block[kBlock];
        for (long r0 = 0; r0 < n; r0 += kBlock) {
            const long m = std::min(kBlock, n - r0);
            for (long i = 0; i < m; ++i) block[i] = value(r0 + i);
            for (long i = 0; i < m; ++i) c[(r0 + i) * stride + k] = block[i];
        }
    }
    SensorGrid grid_;
    Iris iris_;
    double domain_;
    std::vector<std::array<double, 2>> normals_;
    double apothem_ = 1.0;
    const float* texture_;
    int tw_, th_;
};

}  // namespace flaregen_render
