// Unit tests of the renderer core (cpp_runtime/fg_*.hpp), with no Python: a synthetic
// evaluator (an ideal thin lens with a stop at the entrance plane), the sampler, the iris
// geometry, accumulation at the image borders and the energy of both render methods.
// Built and run by tests/test_cpp_core.py, also under -fsanitize=address,undefined.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "fg_render.hpp"

using namespace flaregen_render;

static int failures = 0;
#define CHECK(cond, ...)                                            \
    do {                                                            \
        if (!(cond)) {                                              \
            std::printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
            std::printf(__VA_ARGS__);                               \
            std::printf("\n");                                      \
            ++failures;                                             \
        }                                                           \
    } while (0)

// An ideal lens of focal length f whose sensor sits defocus mm behind the focus: a ray
// (x, y, dx, dy) lands at f * d + (defocus / f) * (-x) (a defocused disc), with the stop at
// the entrance plane (stop crossing = entrance point) and the Jacobian d(out)/d(in).
class ThinLens : public Evaluator {
public:
    ThinLens(double f, double defocus) : f_(f), k_(-defocus / f) {}
    void eval(float* const* in, float* const* out, long n) override {
        for (long r = 0; r < n; ++r) {
            out[0][r] = float(f_ * in[2][r] + k_ * in[0][r]);
            out[1][r] = float(f_ * in[3][r] + k_ * in[1][r]);
            out[2][r] = in[2][r];
            out[3][r] = in[3][r];
            out[4][r] = in[0][r];
            out[5][r] = in[1][r];
            out[6][r] = float(k_);
            out[7][r] = 0.0f;
            out[8][r] = 0.0f;
            out[9][r] = float(k_);
        }
    }

private:
    double f_, k_;
};

// A defocused thin lens whose stop sits behind it, off the axis: the stop crossing is the
// entrance point less shift * (dx, dy), bent by a small quadratic term (a real lens's map
// is not linear), so off axis and stopped down a small, off-centre patch passes.
class ShiftedStop : public Evaluator {
public:
    ShiftedStop(double f, double defocus, double shift) : f_(f), k_(-defocus / f), s_(shift) {}
    void eval(float* const* in, float* const* out, long n) override {
        for (long r = 0; r < n; ++r) {
            const double x = in[0][r], y = in[1][r], dx = in[2][r], dy = in[3][r];
            out[0][r] = float(f_ * dx + k_ * x);
            out[1][r] = float(f_ * dy + k_ * y);
            out[2][r] = float(dx);
            out[3][r] = float(dy);
            out[4][r] = float(x - s_ * dx + 0.01 * (x * x - y * y));
            out[5][r] = float(y - s_ * dy + 0.02 * x * y);
            out[6][r] = float(k_);
            out[7][r] = 0.0f;
            out[8][r] = 0.0f;
            out[9][r] = float(k_);
        }
    }

private:
    double f_, k_, s_;
};

static Plan scene(Method method, int blades) {
    Plan p;
    p.grid = {160, 90, 0.1};
    p.iris = {blades, 0.3, 5.0, true};
    p.domain_radius = 6.0;
    p.aperture_area = 3.14159265358979323846 * 36.0;  // power enters the domain disc
    p.lambert = false;
    p.threads = 2;
    p.n_paths = 1;
    p.n_lambda = 1;
    Job j;
    j.kernel = 0;
    j.n_inputs = 4;
    j.n_outputs = 10;
    j.probe = true;
    j.method = method;
    j.jac = 6;
    j.n_stops = 1;
    j.stop_cols[0] = 4;
    j.stop_cols[1] = 5;
    p.jobs.push_back(j);
    Emitter e;
    e.dx = 0.01;
    e.dy = -0.005;
    e.samples = 400000;
    p.emitters.push_back(e);
    p.probes.push_back({e.dx, e.dy, 0});
    p.spectra = {1.0};
    p.rgb = {1.0, 1.0, 1.0};
    p.prepass.coarse_margin_mm = 4.0;
    p.prepass.fine_margin_mm = 0.4;
    return p;
}

static double total(const RenderOutput& out) {
    double s = 0.0;
    for (float v : out.layers[0]) s += v;
    return s / 3.0;
}

static RenderOutput run(const Plan& p) {
    EvaluatorFactory make = [](const Job&) { return std::make_unique<ThinLens>(50.0, 2.0); };
    return render(p, {{4, 10}}, make, nullptr);
}

static void test_energy_both_methods() {
    // the stop (radius 5) inside the domain disc (radius 6): (5/6)^2 of the power passes,
    // and the defocused disc (radius 5 * 0.04 mm = 0.2 mm = 2 px) lies inside the image
    // (the raster's round stop lost 0.19 % of it while its constraint was |s|^2 - r^2; the
    // chords of the stop circle still lose 0.09 %)
    const double expected = 25.0 / 36.0;
    for (Method m : {Method::Raster, Method::Splat}) {
        const double got = total(run(scene(m, 0)));
        CHECK(std::fabs(got / expected - 1.0) < (m == Method::Raster ? 1.2e-3 : 1e-2),
              "method %d energy %.6f expected %.6f", int(m), got, expected);
    }
    // a hexagonal stop passes its area: 6 r^2 tan(pi/6) (apothem r = 5 cos(pi/6))
    const double a = 5.0 * std::cos(3.14159265358979 / 6.0);
    const double hexagon = 6.0 * a * a * std::tan(3.14159265358979 / 6.0) / (3.14159265358979 * 36.0);
    const double got = total(run(scene(Method::Raster, 6)));
    CHECK(std::fabs(got / hexagon - 1.0) < 3e-3, "hexagon energy %.6f expected %.6f", got, hexagon);
}

static void test_threads_give_the_same_image() {
    Plan one = scene(Method::Raster, 6), two = one;
    one.threads = 1;
    two.threads = 2;
    const auto a = run(one), b = run(two);
    double worst = 0.0, peak = 0.0;
    for (size_t i = 0; i < a.layers[0].size(); ++i) {
        worst = std::max(worst, double(std::fabs(a.layers[0][i] - b.layers[0][i])));
        peak = std::max(peak, double(a.layers[0][i]));
    }
    CHECK(worst <= 1e-6 * peak, "1 vs 2 threads differ by %.3g of the peak", worst / peak);
}

static void test_iris_mask_geometry() {
    Plan p = scene(Method::Splat, 5);
    Aperture ap(p);
    Packet pk;
    pk.reset(4, 10, 4);
    pk.size = 4;
    // points at the apothem (inside by 1e-3 and outside by 1e-3) along a blade normal
    const double a = 5.0 * std::cos(3.14159265358979 / 5.0);
    const double phi = 0.3 + 3.14159265358979 / 5.0;
    const double pts[4][2] = {{(a - 1e-3) * std::cos(phi), (a - 1e-3) * std::sin(phi)},
                              {(a + 1e-3) * std::cos(phi), (a + 1e-3) * std::sin(phi)},
                              {0.0, 0.0},
                              {5.01, 0.0}};
    for (int r = 0; r < 4; ++r) {
        pk.out[0][r] = pk.out[1][r] = 0.0f;
        pk.out[4][r] = float(pts[r][0]);
        pk.out[5][r] = float(pts[r][1]);
    }
    std::vector<uint32_t> pass(4);
    ap.pass_mask(p.jobs[0], pk, 0.0, 1.0, pass.data());
    CHECK(pass[0] == 1 && pass[1] == 0 && pass[2] == 1 && pass[3] == 0, "pass %u %u %u %u",
          pass[0], pass[1], pass[2], pass[3]);
}

static void test_accumulation_at_borders() {
    RgbImage<double> m;
    m.reset(4, 3);
    long outside = 0;
    const double c[3] = {1.0, 2.0, 0.5};
    m.splat(0.0, 0.0, 1.0, c, &outside);  // a corner: three quarters fall outside
    m.splat(2.0, 1.5, 1.0, c, &outside);  // inside
    m.splat(-50.0, 1.0, 1.0, c, &outside);
    m.splat(NAN, 1.0, 1.0, c, &outside);
    double g = 0.0;
    for (size_t i = 1; i < m.data().size(); i += 3) g += m.data()[i];
    CHECK(std::fabs(g - 2.5) < 1e-12, "green total %.6f (expected 1.25 x 2)", g);
    CHECK(outside == 3, "outside %ld", outside);
}

static void test_sampler_stratification() {
    // 4-D Kronecker points: each quarter of [0,1)^2 of the first two dimensions gets N/4
    const Kronecker4 k = kronecker4(7, 11);
    int counts[4] = {0, 0, 0, 0};
    double mean[4] = {0, 0, 0, 0};
    const int n = 4096;
    for (int i = 0; i < n; ++i) {
        double q[4];
        k.at(i, q);
        counts[int(q[0] * 2) + 2 * int(q[1] * 2)]++;
        for (int d = 0; d < 4; ++d) mean[d] += q[d] / n;
    }
    for (int c = 0; c < 4; ++c) CHECK(std::abs(counts[c] - n / 4) <= 8, "quarter %d: %d", c, counts[c]);
    for (int d = 0; d < 4; ++d) CHECK(std::fabs(mean[d] - 0.5) < 2e-3, "mean %d: %.5f", d, mean[d]);
}

static void test_reflectance_and_texture_weight_the_power() {
    const double base = 25.0 / 36.0;
    for (Method m : {Method::Raster, Method::Splat}) {
        // one reflection whose cosine is output 2 (dx = 0.01): Rs, Rp linear in the cosine
        Plan p = scene(m, 0);
        p.reflect_samples = 2;
        p.reflectance = {0.2, 0.6, 0.4, 0.4};
        p.jobs[0].n_reflect = 1;
        p.jobs[0].cos_cols[0] = 2;
        const double factor = 0.5 * ((0.2 + 0.01 * 0.4) + 0.4);
        const double got = total(run(p));
        CHECK(std::fabs(got / (base * factor) - 1.0) < (m == Method::Raster ? 2e-3 : 1e-2),
              "method %d reflectance-weighted energy %.6f expected %.6f", int(m), got,
              base * factor);
        // a 2x2 texture dark on the left, clear on the right: a ramp in x, half on average
        Plan q = scene(m, 0);
        q.texture_w = q.texture_h = 2;
        q.texture = {0.0f, 1.0f, 0.0f, 1.0f};
        const double half = total(run(q));
        CHECK(std::fabs(half / (0.5 * base) - 1.0) < (m == Method::Raster ? 2e-3 : 1e-2),
              "method %d textured energy %.6f expected %.6f", int(m), half, 0.5 * base);
    }
    Plan bad = scene(Method::Raster, 0);
    bad.jobs[0].n_reflect = 1;  // names table row 0 of an empty table
    bool refused = false;
    try {
        run(bad);
    } catch (const PlanError&) {
        refused = true;
    }
    CHECK(refused, "a reflection naming no table row was accepted");
}

static void test_emitter_roles_pick_the_method() {
    // a second emitter that only the other method uses adds nothing
    const double base = 25.0 / 36.0;
    for (Method m : {Method::Raster, Method::Splat}) {
        Plan p = scene(m, 0);
        Emitter other = p.emitters[0];
        other.role = m == Method::Raster ? 1 : 2;
        p.emitters.push_back(other);
        p.spectra.push_back(1.0);
        const double got = total(run(p));
        CHECK(std::fabs(got / base - 1.0) < (m == Method::Raster ? 2e-3 : 1e-2),
              "method %d with an emitter of the other role: energy %.6f expected %.6f",
              int(m), got, base);
    }
}

// The thin lens with a rim whose fitted r^2 is x^2 + y^2 - 24: it dips below 0, and below
// minus the rim's r^2 (16), near the axis, as a fit can; the rim is then at radius sqrt(40),
// outside the stop (radius 5), and cuts nothing.
class DippedRim : public Evaluator {
public:
    void eval(float* const* in, float* const* out, long n) override {
        lens_.eval(in, out, n);
        for (long r = 0; r < n; ++r)
            out[10][r] = float(double(in[0][r]) * in[0][r] + double(in[1][r]) * in[1][r] - 24.0);
    }

private:
    ThinLens lens_{50.0, 2.0};
};

static void test_a_rim_fit_below_zero_cuts_nothing() {
    // (with |r^2| under its root, the rays within sqrt(24 - 16) of the axis came out outside
    // the rim: a hole that took 32 % of the light)
    for (Method m : {Method::Raster, Method::Splat}) {
        Plan p = scene(m, 0);
        p.jobs[0].n_outputs = 11;
        p.jobs[0].n_rims = 1;
        p.jobs[0].rim_cols[0] = 10;
        p.jobs[0].rim_r2[0] = 16.0;
        EvaluatorFactory make = [](const Job&) { return std::make_unique<DippedRim>(); };
        const double got = total(render(p, {{4, 11}}, make, nullptr)), base = 25.0 / 36.0;
        CHECK(std::fabs(got / base - 1.0) < (m == Method::Raster ? 1.2e-3 : 1e-2),
              "method %d with a rim fit below zero: energy %.6f expected %.6f", int(m), got,
              base);
    }
}

static void test_bad_plans_are_refused() {
    Plan p = scene(Method::Raster, 0);
    p.jobs[0].stop_cols[1] = 99;
    bool refused = false;
    try {
        run(p);
    } catch (const PlanError&) {
        refused = true;
    }
    CHECK(refused, "a stop column outside the outputs was accepted");
    Plan q = scene(Method::Raster, 0);
    q.emitters[0].group = 3;  // probes name group 0 only; groups are derived: fine
    q.probes[0].group = 7;
    refused = false;
    try {
        run(q);
    } catch (const PlanError&) {
        refused = true;
    }
    CHECK(refused, "a probe of an unknown group was accepted");
    // a reflectance value out of [0, 1], at the table's end: the render (which checks the
    // values beside its pre-pass) refuses it with check_plan's message
    Plan r = scene(Method::Raster, 0);
    r.reflect_samples = 2;
    r.reflectance = {0.2, 0.6, 0.4, 0.4, 0.1, 0.1, 0.1, 1.5};
    r.jobs[0].n_reflect = 1;
    r.jobs[0].cos_cols[0] = 2;
    std::string message;
    try {
        run(r);
    } catch (const PlanError& e) {
        message = e.what();
    }
    CHECK(message == "render plan: reflectance values must lie in [0, 1]",
          "a reflectance value of 1.5 gave \"%s\"", message.c_str());
}

// The pruned pre-pass keeps exactly the mask of the exhaustive one (every scan and fine point
// evaluated for every probe wavelength), off axis and stopped down, with the spot in the
// image or cut by its edge, for both methods and two probe wavelengths; and it evaluates
// fewer points. For a raster path the mask is its roots (the fine cells kept may be fewer:
// a point that can only keep cells of sure roots is not evaluated).
static void test_pruned_prepass_keeps_every_cell() {
    int cases = 0;
    for (Method method : {Method::Raster, Method::Splat})
        for (double radius : {0.3, 1.0, 2.5})
            for (double d : {0.02, 0.15, 0.17})  // 0.15, 0.17: the spot on the image's edge
                for (int blades : {0, 5}) {
                    Plan p = scene(method, blades);
                    p.iris.stop_radius = radius;
                    p.emitters[0].dx = d;
                    p.emitters[0].dy = -0.4 * d;
                    p.probes[0] = {d, -0.4 * d, 0};
                    p.jobs.push_back(p.jobs[0]);  // a second probe wavelength: a wider spot
                    p.jobs[1].lambda_index = 0;
                    check_plan(p, {{4, 10}});
                    const double defocus = 400.0 / (1.0 + 4.0 * radius);  // spots of ~1-4 mm
                    Mask masks[2];
                    long evaluations[2] = {0, 0};
                    for (int exhaustive = 0; exhaustive < 2; ++exhaustive) {
                        Plan q = p;
                        q.prepass.exhaustive = exhaustive;
                        Context cx(q, [&](const Job& job) {
                            return std::make_unique<ShiftedStop>(
                                50.0, defocus * (&job == &q.jobs[0] ? 1.0 : 1.2), 20.0);
                        });
                        ThreadState st;
                        st.counters.assign(q.jobs.size(), {});
                        prepass(cx, st, 0, 0);
                        masks[exhaustive] = cx.mask(0, 0);
                        for (const auto& c : st.counters) evaluations[exhaustive] += c.prepass;
                    }
                    const Mask &a = masks[0], &b = masks[1];
                    const bool same = a.roots == b.roots && a.cells == b.cells &&
                                      (a.kept == b.kept ||
                                       (method == Method::Raster && a.kept <= b.kept)) &&
                                      a.x0 == b.x0 && a.y0 == b.y0 && a.cell == b.cell;
                    CHECK(same && b.kept > 0, "radius %g d %g blades %d method %d: kept %ld of %ld",
                          radius, d, blades, int(method), a.kept, b.kept);
                    CHECK(evaluations[0] < evaluations[1],
                          "radius %g d %g: pruned %ld evaluations, exhaustive %ld", radius, d,
                          evaluations[0], evaluations[1]);
                    CHECK(method == Method::Splat || a.cells.empty(), "raster paths list no cells");
                    ++cases;
                }
    CHECK(cases == 36, "%d cases", cases);
}

int main() {
    test_energy_both_methods();
    test_threads_give_the_same_image();
    test_iris_mask_geometry();
    test_accumulation_at_borders();
    test_sampler_stratification();
    test_bad_plans_are_refused();
    test_reflectance_and_texture_weight_the_power();
    test_emitter_roles_pick_the_method();
    test_a_rim_fit_below_zero_cuts_nothing();
    test_pruned_prepass_keeps_every_cell();
    std::printf("%s: %d failure(s)\n", failures ? "FAILED" : "ok", failures);
    return failures ? 1 : 0;
}
