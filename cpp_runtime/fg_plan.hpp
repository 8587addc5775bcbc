// The render plan: everything the renderer core takes, in one typed structure, and its
// complete check. Plain C++17 (no Python): the bindings fill a Plan from the driver's typed
// arrays, `check_plan` refuses an inconsistent one before any work starts, and every index
// the core uses later has been checked here.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace flaregen_render {

constexpr int kMaxStops = 8;   // stop crossings of one path (a 4-bounce ghost has at most 5)
constexpr int kMaxRims = 32;   // vignetting rims clipped per path (exact mode: every event)
constexpr int kMaxReflections = 6;  // reflections of one ghost (the deepest family enumerated)

// The image: `width` x `height` pixels of `pixel_mm`, centred on the optical axis.
struct SensorGrid {
    int width = 0, height = 0;
    double pixel_mm = 0.0;
    double half_w() const { return 0.5 * width * pixel_mm; }
    double half_h() const { return 0.5 * height * pixel_mm; }
};

// The aperture: a polygonal iris of `blades` (0: round) at the stop, or at the entrance
// disc when the lens has no stop.
struct Iris {
    int blades = 0;
    double rotation = 0.0;      // radians
    double stop_radius = 0.0;   // mm: the stop's semi-aperture, or the entrance disc's radius
    bool has_stop = false;
};

struct PrepassConfig {
    int coarse = 32, fine = 8;            // coarse grid over the passing square, refinement
    double coarse_margin_mm = 0.0, fine_margin_mm = 0.0;
    bool restrict_pupil = true;
    int scan = 128;                       // grid over the domain square that finds that square
};

struct RasterConfig {
    int max_depth = 6;              // quadtree levels below a coarse pre-pass cell
    double max_cell_px = 64.0;      // refine cells whose sensor image is larger
    double max_bend_px = 0.25;      // refine where the centre (of the map or an edge) bends
    double max_density = 0.004;     // refine where the density leaves linear by this fraction
    double edge_cell_px = 6.0;      // refine cells crossed by an edge down to this size
    double splat_area_px = 1.0;     // triangles smaller than this are splatted at the centroid
    double splat_cell_px = 0.75;    // cells of splatted triangles are split down to this size
};

enum class Method : int { Splat = 0, Raster = 1 };

// One (path, wavelength): its kernel, Fresnel transmission, output columns and method.
struct Job {
    int kernel = -1;              // registry index; -1: the external (exact) evaluator
    int n_inputs = 4, n_outputs = 4;
    double wavelength_nm = 550.0;
    int lambda_index = 0;
    double transmission = 1.0;
    int path_id = 0;
    int layer = 0;
    Method method = Method::Raster;
    bool probe = false;           // the pre-pass probes this job's kernel
    int out_x = 0, out_y = 1, out_dx = 2, out_dy = 3;
    int jac = -1;                 // first of 4 columns d(x, y)/d(x_in, y_in), row-major; -1: none
    int n_stops = 0;
    int stop_cols[2 * kMaxStops] = {};
    int n_rims = 0;
    int rim_cols[kMaxRims] = {};
    double rim_r2[kMaxRims] = {};
    int n_reflect = 0;            // reflections weighted at their angle (fg_fresnel.hpp)
    int cos_cols[kMaxReflections] = {};
    int reflect_rows[kMaxReflections] = {};
};

// A light direction: (dx, dy) on the entrance plane, its footprint half-widths (jx, jy),
// cos(theta_in), its pre-pass group, its sample budget (splat method) and which jobs use it
// (an image source's pixels are splatted; its ghosts may be rasterised per cluster of them).
struct Emitter {
    double dx = 0.0, dy = 0.0, jx = 0.0, jy = 0.0, cos_in = 1.0;
    int group = 0;
    long samples = 0;
    int role = 0;  // 0: every job; 1: splat jobs only; 2: raster jobs only (a cluster)
};

struct Probe {
    double dx = 0.0, dy = 0.0;
    int group = 0;
};

struct Plan {
    SensorGrid grid;
    Iris iris;
    double domain_radius = 0.0;  // mm: rays enter from this disc on z = 0
    double aperture_area = 0.0;  // mm^2: a light's power (intensity x cos) enters this area
    PrepassConfig prepass;
    RasterConfig raster;
    bool lambert = true;
    uint64_t seed = 0;
    int threads = 1;
    long packet = 256;
    long cells_per_unit = 256;
    int n_layers = 1;
    int n_paths = 0;
    int n_lambda = 0;
    std::vector<Job> jobs;
    std::vector<Emitter> emitters;
    std::vector<Probe> probes;
    std::vector<double> spectra;  // emitters x n_lambda
    std::vector<double> rgb;      // n_lambda x 3
    int reflect_samples = 0;          // cosines per reflectance table row
    std::vector<double> reflectance;  // rows x 2 (Rs, Rp) x reflect_samples
    int texture_w = 0, texture_h = 0; // iris transmission texture (0: none)
    std::vector<float> texture;       // texture_h x texture_w, row 0 at +y, values in [0, 1]
    long reflect_rows() const {
        return reflect_samples > 0 ? long(reflectance.size()) / (2L * reflect_samples) : 0;
    }
    int n_groups() const {
        int g = 0;
        for (const auto& e : emitters) g = std::max(g, e.group + 1);
        return std::max(g, 1);
    }
};

class PlanError : public std::invalid_argument {
public:
    using std::invalid_argument::invalid_argument;
};

namespace detail {
inline void require(bool ok, const std::string& what) {
    if (!ok) throw PlanError("render plan: " + what);
}
inline bool finite(double v) { return std::isfinite(v); }
}  // namespace detail

// Kernel shapes the plan's jobs may name: (inputs, outputs) of registry entry i.
struct KernelShape {
    int n_inputs, n_outputs;
};

// Check every field and every index of `p`; throws PlanError naming the first bad one.
inline void check_plan(const Plan& p, const std::vector<KernelShape>& kernels) {
    using detail::finite;
    using detail::require;
    require(p.grid.width >= 1 && p.grid.width <= 16384, "grid.width must be 1..16384");
    require(p.grid.height >= 1 && p.grid.height <= 16384, "grid.height must be 1..16384");
    require(p.grid.pixel_mm > 0 && finite(p.grid.pixel_mm), "grid.pixel_mm must be > 0");
    require(p.iris.blades == 0 || (p.iris.blades >= 3 && p.iris.blades <= 64),
            "iris.blades must be 0 or 3..64");
    require(finite(p.iris.rotation), "iris.rotation must be finite");
    require(p.iris.stop_radius > 0 && finite(p.iris.stop_radius), "iris.stop_radius must be > 0");
    require(p.domain_radius > 0 && finite(p.domain_radius), "domain_radius must be > 0");
    require(p.aperture_area > 0 && finite(p.aperture_area), "aperture_area must be > 0");
    require(p.prepass.coarse >= 1 && p.prepass.coarse <= 128 && p.prepass.fine >= 1 &&
                p.prepass.fine <= 32 && p.prepass.coarse * p.prepass.fine <= 2048,
            "prepass grid sizes must be coarse 1..128, fine 1..32, coarse * fine <= 2048");
    require(p.prepass.scan >= 2 && p.prepass.scan <= 1024, "prepass.scan must be 2..1024");
    require(p.prepass.coarse_margin_mm >= 0 && p.prepass.fine_margin_mm >= 0 &&
                finite(p.prepass.coarse_margin_mm) && finite(p.prepass.fine_margin_mm),
            "prepass margins must be >= 0");
    const RasterConfig& r = p.raster;
    require(r.max_depth >= 0 && r.max_depth <= 8, "raster.max_depth must be 0..8");
    require(r.max_cell_px > 0 && r.max_bend_px > 0 && r.max_density > 0 && r.edge_cell_px > 0 &&
                r.splat_area_px >= 0 && finite(r.max_cell_px) && finite(r.splat_area_px) &&
                r.splat_cell_px > 0 && finite(r.splat_cell_px),
            "raster thresholds must be positive");
    require(p.threads >= 1 && p.threads <= 1024, "threads must be 1..1024");
    require(p.packet >= 1 && p.packet <= (1 << 20), "packet must be 1..2^20");
    require(p.cells_per_unit >= 1, "cells_per_unit must be >= 1");
    require(p.n_layers >= 1 && p.n_layers <= 256, "n_layers must be 1..256");
    require(p.n_paths >= 0 && size_t(p.n_paths) <= p.jobs.size(),
            "n_paths must be 0..the number of jobs (every path has a job)");
    require(p.n_lambda >= 1, "n_lambda must be >= 1");
    require(p.spectra.size() == p.emitters.size() * size_t(p.n_lambda),
            "spectra must hold emitters x n_lambda values");
    require(p.rgb.size() == size_t(p.n_lambda) * 3, "rgb must hold n_lambda x 3 values");
    for (double v : p.spectra) require(finite(v), "spectra must be finite");
    require(p.reflect_samples == 0 ||
                (p.reflect_samples >= 2 && p.reflect_samples <= 65536 &&
                 p.reflectance.size() % (2 * size_t(p.reflect_samples)) == 0),
            "reflectance must hold rows x 2 x reflect_samples values, reflect_samples 2..65536");
    for (double v : p.reflectance)
        require(finite(v) && v >= 0.0 && v <= 1.0, "reflectance values must lie in [0, 1]");
    require((p.texture_w == 0 && p.texture_h == 0 && p.texture.empty()) ||
                (p.texture_w >= 2 && p.texture_h >= 2 && p.texture_w <= 8192 &&
                 p.texture_h <= 8192 && p.texture.size() == size_t(p.texture_w) * p.texture_h),
            "texture must be empty or texture_h x texture_w values, 2..8192 each way");
    for (float v : p.texture)
        require(std::isfinite(v) && v >= 0.0f && v <= 1.0f, "texture values must lie in [0, 1]");
    for (double v : p.rgb) require(finite(v), "rgb weights must be finite");
    const int groups = p.n_groups();
    for (size_t e = 0; e < p.emitters.size(); ++e) {
        const Emitter& m = p.emitters[e];
        const std::string at = "emitters[" + std::to_string(e) + "]";
        require(m.group >= 0 && size_t(m.group) < p.emitters.size(),
                at + ".group must be 0..emitters - 1");
        require(finite(m.dx) && finite(m.dy) && m.dx * m.dx + m.dy * m.dy < 1.0,
                at + ": direction must be finite with dx^2 + dy^2 < 1");
        require(finite(m.jx) && finite(m.jy) && m.jx >= 0 && m.jy >= 0,
                at + ": footprint must be finite and >= 0");
        require(finite(m.cos_in) && m.cos_in >= 0 && m.cos_in <= 1, at + ".cos_in must be in [0, 1]");
        require(m.samples >= 0, at + ".samples must be >= 0");
        require(m.role >= 0 && m.role <= 2, at + ".role must be 0, 1 or 2");
    }
    for (size_t i = 0; i < p.probes.size(); ++i) {
        const Probe& q = p.probes[i];
        require(q.group >= 0 && q.group < groups,
                "probes[" + std::to_string(i) + "].group names no emitter group");
        require(finite(q.dx) && finite(q.dy), "probes must be finite");
    }
    for (size_t j = 0; j < p.jobs.size(); ++j) {
        const Job& b = p.jobs[j];
        const std::string at = "jobs[" + std::to_string(j) + "]";
        require(b.kernel >= -1 && b.kernel < int(kernels.size()),
                at + ".kernel names no registry entry");
        if (b.kernel >= 0)
            require(kernels[b.kernel].n_inputs == b.n_inputs &&
                        kernels[b.kernel].n_outputs == b.n_outputs,
                    at + ": input/output counts differ from its kernel's");
        require(b.n_inputs == 4 || b.n_inputs == 5, at + " needs 4 or 5 kernel inputs");
        require(b.n_outputs >= 4 && b.n_outputs <= 256, at + ".n_outputs must be 4..256");
        require(finite(b.wavelength_nm) && b.wavelength_nm > 0, at + ".wavelength_nm must be > 0");
        require(b.lambda_index >= 0 && b.lambda_index < p.n_lambda,
                at + ".lambda_index out of range");
        require(finite(b.transmission) && b.transmission >= 0, at + ".transmission must be >= 0");
        require(b.path_id >= 0 && b.path_id < p.n_paths, at + ".path_id out of range");
        require(b.layer >= 0 && b.layer < p.n_layers, at + ".layer out of range");
        require(b.method == Method::Splat || b.method == Method::Raster,
                at + ".method must be 0 (splat) or 1 (raster)");
        auto column = [&](int c, const char* what) {
            require(c >= 0 && c < b.n_outputs, at + "." + what + " outside the kernel's outputs");
        };
        column(b.out_x, "out_x");
        column(b.out_y, "out_y");
        column(b.out_dx, "out_dx");
        column(b.out_dy, "out_dy");
        if (b.jac >= 0) require(b.jac + 4 <= b.n_outputs, at + ".jac outside the outputs");
        require(b.n_stops >= 0 && b.n_stops <= kMaxStops, at + ".n_stops must be 0..8");
        for (int c = 0; c < 2 * b.n_stops; ++c) column(b.stop_cols[c], "stop_cols");
        require(b.n_rims >= 0 && b.n_rims <= kMaxRims, at + ".n_rims must be 0..32");
        for (int c = 0; c < b.n_rims; ++c) {
            column(b.rim_cols[c], "rim_cols");
            require(finite(b.rim_r2[c]) && b.rim_r2[c] > 0, at + ".rim_r2 must be > 0");
        }
        require(b.n_reflect >= 0 && b.n_reflect <= kMaxReflections, at + ".n_reflect must be 0..6");
        for (int k = 0; k < b.n_reflect; ++k) {
            column(b.cos_cols[k], "cos_cols");
            require(b.reflect_rows[k] >= 0 && b.reflect_rows[k] < p.reflect_rows(),
                    at + ".reflect_rows names no reflectance table row");
        }
    }
}

}  // namespace flaregen_render
