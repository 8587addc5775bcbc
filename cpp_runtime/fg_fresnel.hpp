// Angle-dependent reflectance of a ghost's reflections. Plain C++.
//
// A job with `n_reflect` > 0 reads, per ray, the incidence cosine of each of its reflections
// from its kernel's outputs (`cos_cols`) and looks up that reflection's s- and p-polarised
// power reflectances in a table of the plan (`reflect_rows`: one row per reflecting surface,
// side and wavelength, Rs then Rp sampled at `reflect_samples` cosines 0, 1/(N-1), .., 1 and
// interpolated linearly). The products are kept per polarisation along the path (exact for
// meridional rays, whose planes of incidence coincide) and averaged for unpolarised light:
// factor = (prod Rs + prod Rp) / 2. The job's `transmission` then holds the rest of the path
// (its refractions at normal incidence); jobs with n_reflect = 0 carry their whole Fresnel
// factor in `transmission`.
#pragma once

#include <algorithm>
#include <cmath>

#include "fg_eval.hpp"
#include "fg_plan.hpp"

namespace flaregen_render {

class Reflectance {
public:
    explicit Reflectance(const Plan& p)
        : table_(p.reflectance.data()), samples_(p.reflect_samples) {}

    // The reflectance factor of ray r of a packet's outputs.
    double at(const Job& job, const float* const* out, long r) const {
        double s = 1.0, pp = 1.0;
        for (int k = 0; k < job.n_reflect; ++k) {
            const double* row = table_ + size_t(job.reflect_rows[k]) * 2 * samples_;
            const double v = out[job.cos_cols[k]][r];
            const double c = v > 0.0 ? std::min(v, 1.0) : 0.0;  // NaN (a failed ray): 0
            const double t = c * (samples_ - 1);
            const int i = std::min(int(t), samples_ - 2);
            const double f = t - i;
            s *= row[i] + f * (row[i + 1] - row[i]);
            pp *= row[samples_ + i] + f * (row[samples_ + i + 1] - row[samples_ + i]);
        }
        return 0.5 * (s + pp);
    }

    // w[r] *= factor for every ray of the packet (nothing to do without reflections).
    void apply(const Job& job, const Packet& pk, float* __restrict w) const {
        if (job.n_reflect == 0) return;
        for (long r = 0; r < pk.size; ++r) w[r] = float(w[r] * at(job, pk.out.data(), r));
    }

private:
    const double* table_;
    int samples_;
};

}  // namespace flaregen_render
