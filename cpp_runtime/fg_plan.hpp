// The render plan: everything the renderer core takes, in one typed structure, and its
// complete check. Plain C++17 (no Python): the bindings fill a Plan from the driver's typed
// arrays, `check_plan` refuses an inconsistent one before any work that could read a bad
// value starts, and every index the core uses later has been checked here. Each field's
// range is checked by check_plan_fields, generated from flaregen/render/plan_schema.py into
// fg_plan_fields.hpp (with the limits kMaxStops, kMaxRims, kMaxReflections); what is not one
// field's range is checked below, as flaregen/render/plan.py checks it, with the same
// messages.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <initializer_list>
#include <vector>

#include "fg_plan_fields.hpp"

namespace flaregen_render {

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
    double rotation_rad = 0.0;
    double stop_radius = 0.0;   // mm: the stop's semi-aperture, or the entrance disc's radius
    bool has_stop = false;
};

struct PrepassConfig {
    int coarse = 32, fine = 8;            // coarse grid over the passing square, refinement
    double coarse_margin_mm = 0.0, fine_margin_mm = 0.0;
    bool restrict_pupil = true;
    int scan = 128;                       // grid over the domain square that finds that square
    bool exhaustive = false;              // evaluate every scan and fine point (no pruning)
};

struct RasterConfig {
    int max_depth = 6;              // quadtree levels below a coarse pre-pass cell
    double max_cell_px = 128.0;     // refine cells whose sensor image is larger
    double max_bend_px = 0.25;      // refine where the centre (of the map or an edge) bends
    double max_density = 0.004;     // refine where the density leaves linear by this fraction
    double edge_cell_px = 6.0;      // refine cells crossed by a bent edge down to this size
    double outside_cell_px = 24.0;  // drop cells outside at every sample from this size down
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

// A plan's table of values: its own (filled like a vector), or lent by the caller for as
// long as the plan is used (the bindings lend numpy's arrays: a session's frames read their
// reflectance table, 14 MB by default, in place instead of copying it).
template <typename T>
class Table {
public:
    Table() = default;
    Table(std::initializer_list<T> values) : own_(values) {}
    Table& operator=(std::initializer_list<T> values) {
        own_ = values;
        lent_ = nullptr;
        return *this;
    }
    void lend(const T* values, size_t n) {
        own_.clear();
        lent_ = values;
        n_ = n;
    }
    const T* data() const { return lent_ ? lent_ : own_.data(); }
    size_t size() const { return lent_ ? n_ : own_.size(); }
    bool empty() const { return size() == 0; }
    const T* begin() const { return data(); }
    const T* end() const { return data() + size(); }

private:
    std::vector<T> own_;
    const T* lent_ = nullptr;
    size_t n_ = 0;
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
    Table<double> reflectance;        // rows x 2 (Rs, Rp) x reflect_samples
    int texture_w = 0, texture_h = 0; // iris transmission texture (0: none)
    Table<float> texture;             // texture_h x texture_w, row 0 at +y, values in [0, 1]
    long reflect_rows() const {
        return reflect_samples > 0 ? long(reflectance.size()) / (2L * reflect_samples) : 0;
    }
    int n_groups() const {
        int g = 0;
        for (const auto& e : emitters) g = std::max(g, e.group + 1);
        return std::max(g, 1);
    }
};

namespace detail {
[[noreturn]] inline void fail(const std::string& what) { throw PlanError("render plan: " + what); }
// (a literal, not a std::string: the checks run per value of the plan's tables, every frame)
inline void require(bool ok, const char* what) {
    if (!ok) fail(what);
}
inline bool finite(double v) { return std::isfinite(v); }
// Whether every value lies in [0, 1] (a NaN or an infinity does not): without a branch per
// value, so that the loop vectorises (the reflectance table has millions).
template <typename T>
inline bool all_in_unit(const T* begin, const T* end) {
    bool ok = true;
    for (const T* v = begin; v != end; ++v) ok &= (*v >= 0) & (*v <= 1);
    return ok;
}
template <typename Values>
inline bool all_in_unit(const Values& values) {
    return all_in_unit(values.data(), values.data() + values.size());
}
}  // namespace detail

// Kernel shapes the plan's jobs may name: (inputs, outputs) of registry entry i.
struct KernelShape {
    int n_inputs, n_outputs;
};

// Check every field and every index of `p`; throws PlanError naming the first bad one: the
// fields' ranges (generated), then what relates fields, in the order plan.py checks them.
// Without `reflectance_values`, all but the range of the reflectance table's values (the
// renderer checks those, 14 MB by default, beside its pre-pass, and if one is out of range
// checks the whole plan again, which then names it).
inline void check_plan(const Plan& p, const std::vector<KernelShape>& kernels,
                       bool reflectance_values = true) {
    using detail::finite;
    using detail::require;
    check_plan_fields(p, static_cast<long long>(kernels.size()));
    const long cells = long(p.prepass.coarse) * p.prepass.fine;
    if (cells > 2048)
        detail::fail("prepass.coarse * prepass.fine must be <= 2048, got " + std::to_string(cells));
    require(p.n_lambda >= 1, "n_lambda must be >= 1");
    require(p.spectra.size() == p.emitters.size() * size_t(p.n_lambda),
            "spectra must hold emitters x n_lambda values");
    require(p.rgb.size() == size_t(p.n_lambda) * 3, "rgb must hold n_lambda x 3 values");
    for (double v : p.spectra) require(finite(v), "spectra must be finite");
    for (double v : p.rgb) require(finite(v), "rgb weights must be finite");
    for (size_t e = 0; e < p.emitters.size(); ++e) {
        const Emitter& m = p.emitters[e];
        if (!(m.dx * m.dx + m.dy * m.dy < 1.0))
            detail::fail("emitters[" + std::to_string(e) + "]: dx^2 + dy^2 must be < 1, got dx " +
                         detail::value_text(m.dx) + ", dy " + detail::value_text(m.dy));
    }
    require(p.reflect_samples == 0 ||
                (p.reflect_samples >= 2 && p.reflect_samples <= 65536 &&
                 p.reflectance.size() % (2 * size_t(p.reflect_samples)) == 0),
            "reflectance must hold rows x 2 x reflect_samples values, reflect_samples 2..65536");
    require(!reflectance_values || detail::all_in_unit(p.reflectance),
            "reflectance values must lie in [0, 1]");
    require((p.texture_w == 0 && p.texture_h == 0 && p.texture.empty()) ||
                (p.texture_w >= 2 && p.texture_h >= 2 && p.texture_w <= 8192 &&
                 p.texture_h <= 8192 && p.texture.size() == size_t(p.texture_w) * p.texture_h),
            "texture must be empty or texture_h x texture_w values, 2..8192 each way");
    require(detail::all_in_unit(p.texture), "texture values must lie in [0, 1]");
    for (size_t j = 0; j < p.jobs.size(); ++j) {
        const Job& b = p.jobs[j];
        if (b.kernel < 0) continue;
        const KernelShape& k = kernels[b.kernel];
        if (k.n_inputs != b.n_inputs || k.n_outputs != b.n_outputs)
            detail::fail("jobs[" + std::to_string(j) + "]: " + std::to_string(b.n_inputs) +
                         " inputs / " + std::to_string(b.n_outputs) + " outputs differ from kernel " +
                         std::to_string(b.kernel) + "'s " + std::to_string(k.n_inputs) + " / " +
                         std::to_string(k.n_outputs));
    }
}

}  // namespace flaregen_render
