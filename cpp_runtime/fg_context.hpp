// What every stage of a render shares: the checked plan, the aperture, how to get an
// evaluator for a job, per-thread state (accumulation buffers and counters) and the pupil
// regions the pre-pass keeps. Plain C++.
#pragma once

#include <atomic>
#include <functional>
#include <memory>
#include <vector>

#include "fg_accum.hpp"
#include "fg_eval.hpp"
#include "fg_fresnel.hpp"
#include "fg_mask.hpp"
#include "fg_plan.hpp"

namespace flaregen_render {

using EvaluatorFactory = std::function<std::unique_ptr<Evaluator>(const Job&)>;

// Kept cells of the pre-pass for one (path, emitter group): fine cells (ix, iy) of a G x G
// grid over the square where the group's rays can pass (lower-left corner x0, y0), with
// G = coarse * fine; cell (ix, iy) spans x0 + ix * cell .. x0 + (ix + 1) * cell. The cells
// themselves are listed only for a path with a splat job (the raster needs the roots).
struct Mask {
    std::vector<int> cells;     // kept fine cells (ix, iy), row by row (splat paths)
    std::vector<int> roots;     // coarse cells (bx, by) holding a kept cell (the raster's roots)
    double x0 = 0.0, y0 = 0.0;  // the grid's lower-left corner (mm)
    double cell = 0.0;          // fine cell size (mm)
    int grid = 0;               // G
    long kept = 0;              // kept fine cells
    double image_px = 0.0;      // their image's area inside the image (pixels), an estimate
    long count() const { return kept; }
};

struct JobCounters {
    long evaluated = 0, landed = 0, prepass = 0, outside = 0, triangles = 0, splats = 0;
    long pixels = 0;
};

struct ThreadState {
    std::vector<RgbImage<double>> layers;        // per layer: the splat method's sums
    std::vector<PlanarImage> raster_layers;  // per layer: the raster method's sums
    std::vector<JobCounters> counters;  // per job
    double kernel_ns = 0.0, raster_ns = 0.0, accum_ns = 0.0;  // time in kernels, triangles,
    double prepass_ns = 0.0, tree_ns = 0.0;  // accumulation, pre-pass and quadtree (no kernel)
    double busy_ns = 0.0;                     // in units of work, all parts
};

struct Context {
    const Plan& plan;
    Aperture aperture;
    Reflectance reflectance;
    EvaluatorFactory make_evaluator;
    std::vector<std::vector<int>> probe_jobs;      // per path: jobs the pre-pass evaluates
    std::vector<char> splats;                      // per path: a job of it splats
    std::vector<std::vector<size_t>> members;      // per emitter group: the splat's emitters
    std::vector<Mask> masks;                       // per (path, group)
    const std::atomic<bool>* cancel = nullptr;

    Context(const Plan& p, EvaluatorFactory make)
        : plan(p), aperture(p), reflectance(p), make_evaluator(std::move(make)) {
        probe_jobs.resize(p.n_paths);
        splats.assign(p.n_paths, 0);
        for (size_t j = 0; j < p.jobs.size(); ++j) {
            if (p.jobs[j].probe) probe_jobs[p.jobs[j].path_id].push_back(int(j));
            if (p.jobs[j].method == Method::Splat) splats[p.jobs[j].path_id] = 1;
        }
        members.resize(p.n_groups());
        for (size_t e = 0; e < p.emitters.size(); ++e)
            if (p.emitters[e].role != 2) members[p.emitters[e].group].push_back(e);
        masks.resize(size_t(p.n_paths) * p.n_groups());
    }
    Mask& mask(int path, int group) { return masks[size_t(path) * plan.n_groups() + group]; }
    const Mask& mask(int path, int group) const {
        return masks[size_t(path) * plan.n_groups() + group];
    }
    bool cancelled() const { return cancel && cancel->load(std::memory_order_relaxed); }

    // Evaluate a packet, timing the kernel.
    void evaluate(ThreadState& st, Evaluator& ev, Packet& pk) const {
        const double t0 = now_ns();
        ev.eval(pk.in.data(), pk.out.data(), pk.size);
        st.kernel_ns += now_ns() - t0;
    }

    // The thread's images of a job's layer (allocated on first use) and its colour weights.
    RgbImage<double>& image(ThreadState& st, const Job& job) const {
        return allocated(st.layers[job.layer]);
    }
    PlanarImage& raster_image(ThreadState& st, const Job& job) const {
        return allocated(st.raster_layers[job.layer]);
    }
    template <typename Image>
    Image& allocated(Image& img) const {
        if (img.empty()) img.reset(plan.grid.width, plan.grid.height);
        return img;
    }
    const double* colour(const Job& job) const { return &plan.rgb[size_t(job.lambda_index) * 3]; }

    // Power of an emitter at a job's wavelength through the plan's aperture area (a region of
    // the entrance plane carries its area / aperture_area of it): cos(theta_in) *
    // transmission * spectrum.
    double emitter_weight(const Job& job, size_t e) const {
        const Emitter& m = plan.emitters[e];
        return m.cos_in * job.transmission * plan.spectra[e * plan.n_lambda + job.lambda_index];
    }
};

}  // namespace flaregen_render
