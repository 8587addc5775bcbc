// Python face of the renderer core (fg_render.hpp): reads the driver's typed plan
// (flaregen/render/plan.py: a dict of scalars and numpy structured arrays whose fields are
// defined once, in flaregen/render/plan_schema.py) and, for exact renders, the lens and
// paths of the native exact tracer (fg_exact.hpp; flaregen/render/exact.py builds them),
// polls for Ctrl-C and progress while the core runs with the GIL released, and returns the
// layer images.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "fg_exact.hpp"
#include "fg_library.hpp"
#include "fg_render.hpp"
#include "frame_arrays.hpp"

namespace flaregen_render {
namespace py = pybind11;

namespace bind {

template <typename T>
T scalar(const py::dict& d, const char* key) {
    if (!d.contains(key)) throw PlanError(std::string("render plan: missing config key ") + key);
    try {
        return d[key].cast<T>();
    } catch (const py::cast_error&) {
        throw PlanError(std::string("render plan: config key ") + key + " has the wrong type");
    }
}

// Field `name` of a structured array as a C-contiguous (rows, width) array of T.
template <typename T>
py::array_t<T, py::array::c_style | py::array::forcecast> field(const py::array& rec,
                                                                const char* name, long width) {
    py::object f;
    try {
        f = rec[py::str(name)];
    } catch (const py::error_already_set&) {
        throw PlanError(std::string("render plan: missing field ") + name);
    }
    auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(f);
    if (!a) throw PlanError(std::string("render plan: field ") + name + " has the wrong type");
    const long rows = long(rec.size());
    if (a.size() != rows * width)
        throw PlanError(std::string("render plan: field ") + name + " has the wrong shape");
    return a;
}

// Optional tables: reflectance (rows, 2, samples) float64 and texture (h, w) float32, lent
// to the plan: the arrays returned must outlive its use.
struct LentTables {
    py::object reflectance, texture;
};
inline LentTables read_tables(Plan& p, const py::object& reflectance, const py::object& texture) {
    LentTables lent;
    if (!reflectance.is_none()) {
        auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(reflectance);
        if (!a || a.ndim() != 3 || a.shape(1) != 2)
            throw PlanError("render plan: reflectance must be a (rows, 2, samples) float array");
        p.reflect_samples = int(a.shape(2));
        p.reflectance.lend(a.data(), size_t(a.size()));
        lent.reflectance = a;
    }
    if (!texture.is_none()) {
        auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(texture);
        if (!a || a.ndim() != 2)
            throw PlanError("render plan: texture must be a 2-D float array");
        p.texture_h = int(a.shape(0));
        p.texture_w = int(a.shape(1));
        p.texture.lend(a.data(), size_t(a.size()));
        lent.texture = a;
    }
    return lent;
}

inline Plan read_plan(const py::dict& c, const py::array& jobs, const py::array& emitters,
                      const py::array& probes, const py::array& spectra, const py::array& rgb) {
    Plan p;
    p.grid = {scalar<int>(c, "width"), scalar<int>(c, "height"), scalar<double>(c, "pixel_mm")};
    p.iris = {scalar<int>(c, "blades"), scalar<double>(c, "iris_rotation"),
              scalar<double>(c, "stop_radius"), scalar<bool>(c, "has_stop")};
    p.domain_radius = scalar<double>(c, "domain_radius");
    p.aperture_area = scalar<double>(c, "aperture_area");
    p.prepass = {scalar<int>(c, "coarse"), scalar<int>(c, "fine"),
                 scalar<double>(c, "coarse_margin_mm"), scalar<double>(c, "fine_margin_mm"),
                 scalar<bool>(c, "restrict_pupil"), scalar<int>(c, "scan"),
                 scalar<bool>(c, "exhaustive")};
    p.raster = {scalar<int>(c, "max_depth"), scalar<double>(c, "max_cell_px"),
                scalar<double>(c, "max_bend_px"), scalar<double>(c, "max_density"),
                scalar<double>(c, "edge_cell_px"), scalar<double>(c, "outside_cell_px"),
                scalar<double>(c, "splat_area_px"),
                scalar<double>(c, "splat_cell_px")};
    p.lambert = scalar<bool>(c, "lambert");
    p.seed = scalar<uint64_t>(c, "seed");
    p.threads = scalar<int>(c, "threads");
    p.packet = scalar<long>(c, "packet");
    p.cells_per_unit = scalar<long>(c, "cells_per_unit");
    p.n_layers = scalar<int>(c, "n_layers");
    p.n_paths = scalar<int>(c, "n_paths");
    p.n_lambda = scalar<int>(c, "n_lambda");
    const long nj = long(jobs.size());
    auto kernel = field<int>(jobs, "kernel", 1), n_in = field<int>(jobs, "n_inputs", 1),
         n_out = field<int>(jobs, "n_outputs", 1), li = field<int>(jobs, "lambda_index", 1),
         path = field<int>(jobs, "path_id", 1), layer = field<int>(jobs, "layer", 1),
         probe = field<int>(jobs, "probe", 1), method = field<int>(jobs, "method", 1), ox = field<int>(jobs, "out_x", 1),
         oy = field<int>(jobs, "out_y", 1), odx = field<int>(jobs, "out_dx", 1),
         ody = field<int>(jobs, "out_dy", 1), jac = field<int>(jobs, "jac", 1),
         ns = field<int>(jobs, "n_stops", 1), sc = field<int>(jobs, "stop_cols", 2 * kMaxStops),
         nr = field<int>(jobs, "n_rims", 1), rc = field<int>(jobs, "rim_cols", kMaxRims),
         nf = field<int>(jobs, "n_reflect", 1), cc = field<int>(jobs, "cos_cols", kMaxReflections),
         rr = field<int>(jobs, "reflect_rows", kMaxReflections);
    auto wl = field<double>(jobs, "wavelength_nm", 1),
         tr = field<double>(jobs, "transmission", 1), r2 = field<double>(jobs, "rim_r2", kMaxRims);
    for (long j = 0; j < nj; ++j) {
        Job b;
        b.kernel = kernel.at(j);
        b.n_inputs = n_in.at(j);
        b.n_outputs = n_out.at(j);
        b.wavelength_nm = wl.at(j);
        b.lambda_index = li.at(j);
        b.transmission = tr.at(j);
        b.path_id = path.at(j);
        b.layer = layer.at(j);
        b.probe = probe.at(j) != 0;
        b.method = Method(method.at(j));
        b.out_x = ox.at(j);
        b.out_y = oy.at(j);
        b.out_dx = odx.at(j);
        b.out_dy = ody.at(j);
        b.jac = jac.at(j);
        b.n_stops = ns.at(j);
        b.n_rims = nr.at(j);
        for (int k = 0; k < 2 * kMaxStops; ++k) b.stop_cols[k] = sc.data()[j * 2 * kMaxStops + k];
        for (int k = 0; k < kMaxRims; ++k) {
            b.rim_cols[k] = rc.data()[j * kMaxRims + k];
            b.rim_r2[k] = r2.data()[j * kMaxRims + k];
        }
        b.n_reflect = nf.at(j);
        for (int k = 0; k < kMaxReflections; ++k) {
            b.cos_cols[k] = cc.data()[j * kMaxReflections + k];
            b.reflect_rows[k] = rr.data()[j * kMaxReflections + k];
        }
        p.jobs.push_back(b);
    }
    const long ne = long(emitters.size());
    auto edx = field<double>(emitters, "dx", 1), edy = field<double>(emitters, "dy", 1),
         ejx = field<double>(emitters, "jx", 1), ejy = field<double>(emitters, "jy", 1),
         ecos = field<double>(emitters, "cos_in", 1);
    auto egroup = field<int>(emitters, "group", 1), erole = field<int>(emitters, "role", 1);
    auto esamples = field<long>(emitters, "samples", 1);
    for (long e = 0; e < ne; ++e)
        p.emitters.push_back({edx.at(e), edy.at(e), ejx.at(e), ejy.at(e), ecos.at(e),
                              egroup.at(e), esamples.at(e), erole.at(e)});
    auto pdx = field<double>(probes, "dx", 1), pdy = field<double>(probes, "dy", 1);
    auto pgroup = field<int>(probes, "group", 1);
    for (long q = 0; q < long(probes.size()); ++q)
        p.probes.push_back({pdx.at(q), pdy.at(q), pgroup.at(q)});
    auto sp = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(spectra);
    auto rg = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(rgb);
    if (!sp || !rg) throw PlanError("render plan: spectra and rgb must be float arrays");
    p.spectra.assign(sp.data(), sp.data() + sp.size());
    p.rgb.assign(rg.data(), rg.data() + rg.size());
    return p;
}

// The exact tracer's lens and per-job paths: {"surfaces": (S, 2) curvature and vertex z,
// "sensor_z", "offsets": (jobs + 1) rows of "events" per job, "events": (E, 5) int surface,
// reflect, stop_col, rim_col, cos_col, "eta": (E) n_in / n_out}.
inline ExactLens read_exact(const py::dict& d, const Plan& plan) {
    using Ints = py::array_t<int, py::array::c_style | py::array::forcecast>;
    using Reals = py::array_t<double, py::array::c_style | py::array::forcecast>;
    auto array = [&](const char* key, auto kind) {
        if (!d.contains(key)) throw PlanError(std::string("exact tracer: missing ") + key);
        auto a = decltype(kind)::ensure(d[key]);
        if (!a) throw PlanError(std::string("exact tracer: ") + key + " has the wrong type");
        return a;
    };
    auto surfaces = array("surfaces", Reals()), eta = array("eta", Reals());
    auto offsets = array("offsets", Ints()), events = array("events", Ints());
    const long ns = surfaces.ndim() == 2 && surfaces.shape(1) == 2 ? long(surfaces.shape(0)) : -1;
    const long ne = events.ndim() == 2 && events.shape(1) == 5 ? long(events.shape(0)) : -1;
    if (ns < 1 || ne < 0 || eta.size() != ne || offsets.size() != long(plan.jobs.size()) + 1)
        throw PlanError("exact tracer: surfaces, events, eta and offsets disagree in shape");
    ExactLens lens;
    lens.sensor_z = scalar<double>(d, "sensor_z");
    for (long i = 0; i < ns; ++i) lens.surfaces.push_back({surfaces.at(i, 0), surfaces.at(i, 1)});
    for (size_t j = 0; j < plan.jobs.size(); ++j) {
        const Job& job = plan.jobs[j];
        ExactPath path;
        path.n_outputs = job.n_outputs;
        path.jac_col = job.jac;
        const long lo = offsets.at(j), hi = offsets.at(j + 1);
        if (lo < 0 || hi < lo || hi > ne) throw PlanError("exact tracer: bad event offsets");
        for (long e = lo; e < hi; ++e) {
            ExactEvent ev{events.at(e, 0), events.at(e, 1) != 0, eta.at(e), events.at(e, 2),
                          events.at(e, 3), events.at(e, 4)};
            const bool stop_ok = ev.stop_col < 0 || ev.stop_col + 1 < job.n_outputs;
            if (ev.surface < 0 || ev.surface >= ns || !std::isfinite(ev.eta) || ev.eta <= 0 ||
                !stop_ok || ev.rim_col >= job.n_outputs || ev.cos_col >= job.n_outputs)
                throw PlanError("exact tracer: event " + std::to_string(e) + " of job " +
                                std::to_string(j) + " is out of range");
            path.events.push_back(ev);
        }
        if (job.kernel < 0 && (job.out_x != 0 || job.out_y != 1 || job.out_dx != 2 ||
                               job.out_dy != 3 || job.n_inputs != 4))
            throw PlanError("exact tracer: job " + std::to_string(j) +
                            " must take (x, y, dx, dy) and give x, y, dx, dy first");
        lens.jobs.push_back(std::move(path));
    }
    return lens;
}

}  // namespace bind

// library.render(config, jobs, emitters, probes, spectra (E, L), rgb (L, 3), exact, progress,
//                reflectance (rows, 2, samples), texture (h, w))
//   -> (list of layer images (H, W, 3) float32, stats); jobs name kernels of `library`.
inline py::tuple render_py(const KernelLibrary& library,
                           py::dict config, py::array jobs, py::array emitters, py::array probes,
                           py::array spectra, py::array rgb, py::object exact,
                           py::object progress, py::object reflectance, py::object texture) {
    Plan plan = bind::read_plan(config, jobs, emitters, probes, spectra, rgb);
    const bind::LentTables lent = bind::read_tables(plan, reflectance, texture);
    const int count = library.count();
    const fg_kernel_info* registry = library.kernels();
    std::vector<KernelShape> shapes;
    for (int i = 0; i < count; ++i)
        shapes.push_back({registry[i].unit->n_inputs, registry[i].unit->n_outputs});
    for (const Job& j : plan.jobs)
        if (j.kernel < 0 && exact.is_none())
            throw PlanError("render plan: a job needs the exact tracer, but none was given");
    const ExactLens exact_lens = exact.is_none() ? ExactLens{}
                                                 : bind::read_exact(exact.cast<py::dict>(), plan);
    EvaluatorFactory make = [&](const Job& job) -> std::unique_ptr<Evaluator> {
        if (job.kernel < 0)
            return std::make_unique<ExactEvaluator>(exact_lens, int(&job - plan.jobs.data()));
        return std::make_unique<KernelEvaluator>(&registry[job.kernel]);
    };
    std::unique_ptr<py::error_already_set> failure;
    PollFn poll = [&](long done, long total) {
        py::gil_scoped_acquire gil;
        if (PyErr_CheckSignals() != 0) {
            failure = std::make_unique<py::error_already_set>();
            return false;
        }
        if (!progress.is_none()) {
            try {
                progress(done, total);
            } catch (py::error_already_set& e) {
                failure = std::make_unique<py::error_already_set>(std::move(e));
                return false;
            }
        }
        return true;
    };
    RenderOutput out;
    try {
        py::gil_scoped_release release;
        out = render(plan, shapes, make, poll);
    } catch (const Cancelled&) {
        if (failure) throw std::move(*failure);
        throw;
    }
    if (!progress.is_none()) progress(1, 1);
    py::list layers;
    for (auto& layer : out.layers) {  // handed to numpy as they are (no copy)
        py::capsule owner(layer.data(), [](void* p) { std::free(p); });
        float* pixels = layer.release();  // (the capsule frees them now)
        layers.append(py::array_t<float>({long(plan.grid.height), long(plan.grid.width), 3L},
                                         pixels, owner));
    }
    py::dict stats;
    std::vector<long> evaluated, landed, prepass, outside, triangles, splats, pixels;
    for (const auto& c : out.counters) {
        evaluated.push_back(c.evaluated);
        landed.push_back(c.landed);
        prepass.push_back(c.prepass);
        outside.push_back(c.outside);
        triangles.push_back(c.triangles);
        splats.push_back(c.splats);
        pixels.push_back(c.pixels);
    }
    stats["evaluated"] = evaluated;
    stats["landed"] = landed;
    stats["prepass"] = prepass;
    stats["outside"] = outside;
    stats["triangles"] = triangles;
    stats["splats"] = splats;
    stats["pixels"] = pixels;
    stats["kept_cells"] = out.kept_cells;
    stats["kernel_seconds"] = out.kernel_seconds;
    stats["raster_seconds"] = out.raster_seconds;
    stats["accumulate_seconds"] = out.accumulate_seconds;
    stats["prepass_seconds"] = out.prepass_seconds;
    stats["tree_seconds"] = out.tree_seconds;
    stats["busy_seconds"] = out.busy_seconds;
    stats["busiest_thread_seconds"] = out.busiest_seconds;
    stats["threads"] = out.threads;
    return py::make_tuple(layers, stats);
}

inline void bind_module(py::module_& m, py::class_<KernelLibrary>& library) {
    m.def("combine_layers", &combine_layers_py, py::arg("layers"), py::arg("floor"),
          py::arg("image"), py::arg("ghost"), py::arg("write_back"), py::arg("threads") = 1,
          "a render's image and ghosts' image from its float32 layers (+0, gamut fix)");
    m.def("place_burst", &place_burst_py, py::arg("image"), py::arg("burst"), py::arg("gain"),
          py::arg("x"), py::arg("y"), py::arg("threads") = 1,
          "in place: image += burst * gain at pixel (x, y)");
    py::register_exception<PlanError>(m, "PlanError", PyExc_ValueError);
    py::register_exception<Cancelled>(m, "Cancelled", PyExc_RuntimeError);
    library.def("render", &render_py, py::arg("config"), py::arg("jobs"), py::arg("emitters"),
          py::arg("probes"), py::arg("spectra"), py::arg("rgb"), py::arg("exact") = py::none(),
          py::arg("progress") = py::none(), py::arg("reflectance") = py::none(),
          py::arg("texture") = py::none(),
          "render a checked plan into layer images; returns (layers, stats)");
}

}  // namespace flaregen_render
