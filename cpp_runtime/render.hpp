// flaregen renderer, Python entry point: converts the driver's arguments
// (flaregen/render/driver.py) and runs the renderer of fg_renderer.hpp.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <stdexcept>
#include <vector>

#include "fg_renderer.hpp"

namespace flaregen_render {

inline Config parse_config(const py::dict& d) {
    Config c;
    c.width = d["width"].cast<int>();
    c.height = d["height"].cast<int>();
    c.pixel_mm = d["pixel_mm"].cast<double>();
    c.half_w = d["half_w"].cast<double>();
    c.half_h = d["half_h"].cast<double>();
    c.blades = d["blades"].cast<int>();
    c.iris_rotation = d["iris_rotation"].cast<double>();
    c.stop_radius = d["stop_radius"].cast<double>();
    c.has_stop = d["has_stop"].cast<bool>();
    c.entrance_radius = d["entrance_radius"].cast<double>();
    c.coarse = d["coarse"].cast<int>();
    c.fine = d["fine"].cast<int>();
    c.coarse_margin_mm = d["coarse_margin_mm"].cast<double>();
    c.fine_margin_mm = d["fine_margin_mm"].cast<double>();
    c.restrict_pupil = d["restrict_pupil"].cast<bool>();
    c.lambert = d["lambert"].cast<bool>();
    c.seed = d["seed"].cast<uint64_t>();
    c.threads = d["threads"].cast<int>();
    c.packet = d["packet"].cast<long>();
    c.cells_per_unit = d["cells_per_unit"].cast<long>();
    if (c.width <= 0 || c.height <= 0 || c.pixel_mm <= 0 || c.packet <= 0 ||
        c.cells_per_unit <= 0 || c.coarse <= 0 || c.fine <= 0 || c.entrance_radius <= 0)
        throw std::invalid_argument("render: bad image, grid or packet configuration");
    return c;
}

inline Job parse_job(const py::dict& d) {
    Job j;
    j.kernel = d["kernel"].cast<int>();
    j.n_inputs = d["n_inputs"].cast<int>();
    j.n_outputs = d["n_outputs"].cast<int>();
    j.wavelength_nm = d["wavelength_nm"].cast<double>();
    j.lambda_index = d["lambda_index"].cast<int>();
    j.transmission = d["transmission"].cast<double>();
    j.out_x = d["out_x"].cast<int>();
    j.out_y = d["out_y"].cast<int>();
    j.out_dx = d["out_dx"].cast<int>();
    j.out_dy = d["out_dy"].cast<int>();
    j.stop_cols = d["stop_cols"].cast<std::vector<int>>();
    j.rim_cols = d["rim_cols"].cast<std::vector<int>>();
    j.rim_r2 = d["rim_r2"].cast<std::vector<double>>();
    j.path_id = d["path_id"].cast<int>();
    return j;
}

// render(config, jobs, probe_jobs, emitters (E, 6), samples (E,), probes (P, 3),
//        spectra (E, L), rgb (L, 3), exact, progress) -> (image (H, W, 3) float32, stats)
inline py::tuple render(py::dict config, py::list jobs, std::vector<std::vector<int>> probe_jobs,
                        py::array_t<double, py::array::c_style | py::array::forcecast> emitters,
                        py::array_t<long, py::array::c_style | py::array::forcecast> samples,
                        py::array_t<double, py::array::c_style | py::array::forcecast> probes,
                        py::array_t<double, py::array::c_style | py::array::forcecast> spectra,
                        py::array_t<double, py::array::c_style | py::array::forcecast> rgb,
                        py::object exact, py::object progress) {
    Config c = parse_config(config);
    std::vector<Job> js;
    for (auto item : jobs) js.push_back(parse_job(item.cast<py::dict>()));
    if (emitters.ndim() != 2 || emitters.shape(1) != 6 || samples.ndim() != 1 ||
        samples.shape(0) != emitters.shape(0))
        throw std::invalid_argument("render: emitters must be (E, 6) with E sample counts");
    auto ev = emitters.unchecked<2>();
    auto sv = samples.unchecked<1>();
    std::vector<Emitter> es;
    for (long e = 0; e < ev.shape(0); ++e)
        es.push_back({ev(e, 0), ev(e, 1), ev(e, 2), ev(e, 3), ev(e, 4), int(ev(e, 5)), sv(e)});
    if (probes.ndim() != 2 || probes.shape(1) != 3)
        throw std::invalid_argument("render: probes must be (P, 3)");
    auto pv = probes.unchecked<2>();
    std::vector<Probe> ps;
    for (long p = 0; p < pv.shape(0); ++p) ps.push_back({pv(p, 0), pv(p, 1), int(pv(p, 2))});
    if (spectra.ndim() != 2 || spectra.shape(0) != emitters.shape(0))
        throw std::invalid_argument("render: spectra must be (E, L)");
    const int n_lambda = int(spectra.shape(1));
    if (rgb.ndim() != 2 || rgb.shape(0) != n_lambda || rgb.shape(1) != 3)
        throw std::invalid_argument("render: rgb weights must be (L, 3)");
    for (const auto& j : js)
        if (j.lambda_index < 0 || j.lambda_index >= n_lambda)
            throw std::out_of_range("render: a job's wavelength index is out of range");
    std::vector<double> sp(spectra.data(), spectra.data() + spectra.size());
    std::vector<double> rg(rgb.data(), rgb.data() + rgb.size());
    Renderer r(c, std::move(js), std::move(probe_jobs), std::move(es), std::move(ps),
               std::move(sp), n_lambda, std::move(rg), exact);
    return r.run(progress);
}

inline void bind(py::module_& m) {
    m.def("render", &render, py::arg("config"), py::arg("jobs"), py::arg("probe_jobs"),
          py::arg("emitters"), py::arg("samples"), py::arg("probes"), py::arg("spectra"),
          py::arg("rgb"), py::arg("exact") = py::none(), py::arg("progress") = py::none(),
          "render jobs x emitters into an (H, W, 3) float32 image; returns (image, stats)");
}

}  // namespace flaregen_render
