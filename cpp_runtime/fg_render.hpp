// The renderer core: a checked Plan in, layer images and statistics out. Plain C++17, so it
// builds and is tested without Python (tests/cpp/); the bindings add the Python face.
//
// Two phases, each split into units, so that a render is deterministic for a seed and a
// thread count: (1) the pupil pre-pass per (path, emitter group) (fg_prepass.hpp), each
// unit's mask its own, taken by the next free thread; (2) units that threads take
// statically (a unit's thread follows from the plan alone, see assign_units; thread images
// are summed in a fixed order): per job the splat method's sample units
// (fg_splat.hpp), or per path the raster method's (path, emitter) units (fg_raster.hpp: one
// quadtree for the path's wavelengths), as each job says. The calling thread waits and
// calls `poll` every 50 ms with the units done; `poll` returning false cancels the render
// (workers stop within a unit's work, and `render` throws Cancelled).
#pragma once

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include "fg_context.hpp"
#include "fg_parallel.hpp"
#include "fg_prepass.hpp"
#include "fg_raster.hpp"
#include "fg_splat.hpp"

namespace flaregen_render {

class Cancelled : public std::runtime_error {
public:
    Cancelled() : std::runtime_error("render cancelled") {}
};

// A layer image, (height, width, 3) floats, unset until the threads that sum it write every
// row (so that they, not one thread, first touch its pages).
class LayerImage {
public:
    explicit LayerImage(size_t n) : data_(unset_floats(n)), n_(n) {}
    float* data() { return data_.get(); }
    const float* data() const { return data_.get(); }
    size_t size() const { return n_; }
    float operator[](size_t i) const { return data_[i]; }
    const float* begin() const { return data_.get(); }
    const float* end() const { return data_.get() + n_; }
    // The pixels, handed over: the caller frees them with std::free.
    float* release() {
        n_ = 0;
        return data_.release();
    }

private:
    FloatArray data_;
    size_t n_;
};

struct RenderOutput {
    std::vector<LayerImage> layers;  // n_layers images, (height, width, 3)
    std::vector<JobCounters> counters;       // per job
    std::vector<long> kept_cells;            // per (path, group)
    double kernel_seconds = 0.0, raster_seconds = 0.0, accumulate_seconds = 0.0;
    double prepass_seconds = 0.0, tree_seconds = 0.0;  // thread-seconds, kernels excluded
    double busy_seconds = 0.0, busiest_seconds = 0.0;  // in units: all threads, the busiest
    int threads = 1;
};

using PollFn = std::function<bool(long done, long total)>;

namespace detail {

// Threads for units: the first n_round units (many small ones) round-robin, the rest (one
// path's raster each, few and uneven) longest first to the least loaded thread by their
// `cost`, ties to the lower index: deterministic for a plan and a thread count.
template <typename Unit>
std::vector<int> assign_units(const std::vector<Unit>& units, size_t n_round, int threads) {
    std::vector<int> owner(units.size());
    for (size_t u = 0; u < n_round; ++u) owner[u] = int(u % threads);
    std::vector<size_t> order;
    for (size_t u = n_round; u < units.size(); ++u) order.push_back(u);
    std::stable_sort(order.begin(), order.end(),
                     [&](size_t a, size_t b) { return units[a].cost > units[b].cost; });
    std::vector<double> load(threads, 0.0);
    for (size_t u : order) {
        const int t = int(std::min_element(load.begin(), load.end()) - load.begin());
        owner[u] = t;
        load[t] += units[u].cost;
    }
    return owner;
}

// The estimated work of a raster unit over mask m at `waves` wavelengths, in pixel-wavelengths:
// its quadtree and triangles, about as much as 250 pixels per root (fitted to the units' times
// on a Zen 2), and its pixels, the image area the pre-pass estimates (it is 0 where the
// pre-pass did not restrict the pupil).
inline double raster_cost(const Mask& m, size_t waves) {
    constexpr double kPerRoot = 250.0;
    return double(waves) * (kPerRoot * double(m.roots.size() / 2) + m.image_px);
}

template <typename T>
inline bool all_zero(const T* values, size_t n) {
    for (size_t i = 0; i < n; ++i)
        if (values[i] != T(0)) return false;
    return true;
}

// Whether every thread's row y of layer l is zero (a row no triangle or splat reached).
inline bool zero_row(const std::vector<ThreadState>& states, int l, int width, int y) {
    const size_t n = size_t(width);
    for (const auto& s : states) {
        if (!s.layers[l].empty() && !all_zero(s.layers[l].data().data() + 3 * n * y, 3 * n))
            return false;
        if (!s.raster_layers[l].empty() && s.raster_layers[l].open(y)) return false;
    }
    return true;
}

// Rows y0..y1 - 1 of layer l into `image` ((height, width, 3) interleaved): the threads'
// images summed in double, thread by thread (splat image, then raster image), a row at a
// time into a plane of sums per colour (the raster images' rows add in contiguous loops); a
// row that is zero in every thread's image is written as zeros (layer values are never -0).
inline void sum_layer_rows(const std::vector<ThreadState>& states, int l, int width, int y0,
                           int y1, float* image) {
    const size_t n = size_t(width);
    std::vector<double> sum(3 * n);  // plane c at c * n
    for (int y = y0; y < y1; ++y) {
        const size_t p0 = size_t(y) * n;
        float* out = image + 3 * p0;
        if (zero_row(states, l, width, y)) {
            std::fill_n(out, 3 * n, 0.0f);
            continue;
        }
        std::fill(sum.begin(), sum.end(), 0.0);
        for (const auto& s : states) {
            if (!s.layers[l].empty()) {
                const double* src = s.layers[l].data().data() + 3 * p0;
                for (int c = 0; c < 3; ++c)
                    for (size_t i = 0; i < n; ++i) sum[c * n + i] += src[3 * i + c];
            }
            if (!s.raster_layers[l].empty() && s.raster_layers[l].open(y))
                for (int c = 0; c < 3; ++c) {
                    const float* __restrict src = s.raster_layers[l].row(c, y);
                    double* __restrict dst = sum.data() + c * n;
                    for (size_t i = 0; i < n; ++i) dst[i] += src[i];
                }
        }
        for (size_t i = 0; i < n; ++i)
            for (int c = 0; c < 3; ++c) out[3 * i + c] = float(sum[c * n + i]);
    }
}

}  // namespace detail

inline RenderOutput render(const Plan& plan, const std::vector<KernelShape>& shapes,
                           EvaluatorFactory make, const PollFn& poll) {
    check_plan(plan, shapes, false);  // the reflectance values beside the pre-pass, below
    const int threads = plan.threads;
    Context cx(plan, std::move(make));
    std::atomic<bool> cancel{false};
    cx.cancel = &cancel;
    std::vector<ThreadState> states(threads);
    for (auto& s : states) {
        s.layers.resize(plan.n_layers);
        s.raster_layers.resize(plan.n_layers);
        s.counters.assign(plan.jobs.size(), {});
    }
    const int groups = plan.n_groups();
    const long n_pre = long(plan.n_paths) * groups;
    std::atomic<long> done{0}, total{n_pre};
    std::exception_ptr error;
    std::mutex error_lock;
    // unit u runs on thread owner[u], in the order of u; without owners, units whose
    // products do not depend on the thread (a pre-pass unit's mask) go to the next free
    // thread in the order of u, so that a thread the system holds back delays no other
    auto run_phase = [&](long count, const std::vector<int>* owner, auto&& work) {
        std::vector<std::thread> pool;
        int running = threads;
        std::mutex lock;
        std::condition_variable finished;
        std::atomic<long> next{0};
        for (int t = 0; t < threads; ++t)
            pool.emplace_back([&, t]() {
                try {
                    for (long u = owner ? 0 : next++; u < count && !cancel;
                         u = owner ? u + 1 : next++) {
                        if (owner && (*owner)[u] != t) continue;
                        const double t0 = now_ns();
                        work(states[t], u);
                        states[t].busy_ns += now_ns() - t0;
                        ++done;
                    }
                } catch (...) {
                    std::lock_guard<std::mutex> hold(error_lock);
                    if (!error) error = std::current_exception();
                    cancel = true;
                }
                std::lock_guard<std::mutex> hold(lock);
                if (--running == 0) finished.notify_all();
            });
        std::unique_lock<std::mutex> hold(lock);
        while (!finished.wait_for(hold, std::chrono::milliseconds(50),
                                  [&] { return running == 0; })) {
            hold.unlock();
            if (!cancel && poll && !poll(done.load(), total.load())) cancel = true;
            hold.lock();
        }
        hold.unlock();
        for (auto& th : pool) th.join();
    };
    // each pre-pass unit also checks a share of the reflectance table's values (it is not
    // read before the raster phase): memory-bound, that overlaps the other thread's pre-pass
    std::atomic<bool> table_ok{true};
    const size_t table = plan.reflectance.size(), share = (table + n_pre - 1) / size_t(n_pre);
    run_phase(n_pre, nullptr, [&](ThreadState& st, long u) {
        const double t0 = now_ns(), k0 = st.kernel_ns;
        const size_t a = std::min(table, size_t(u) * share), b = std::min(table, a + share);
        if (!detail::all_in_unit(plan.reflectance.data() + a, plan.reflectance.data() + b))
            table_ok = false;
        prepass(cx, st, int(u / groups), int(u % groups));
        st.prepass_ns += now_ns() - t0 - (st.kernel_ns - k0);
    });
    if (!table_ok) check_plan(plan, shapes);  // (throws, naming the first bad field)
    struct Unit {
        int job, group;  // raster: job = path
        long c0, c1;     // splat: cell range (c0 < 0: sparse); raster: c0 = emitter
        double cost;     // an estimate, for the raster units' assignment
    };
    std::vector<Unit> units;
    std::vector<std::vector<int>> raster_jobs(plan.n_paths);  // per path, in job order
    if (!cancel && !error) {
        for (size_t j = 0; j < plan.jobs.size(); ++j) {
            const int path = plan.jobs[j].path_id;
            if (plan.jobs[j].method == Method::Raster) {
                raster_jobs[path].push_back(int(j));
                continue;
            }
            for (int g = 0; g < groups; ++g) {
                const long K = cx.mask(path, g).count();
                for (long c = 0; c < K; c += plan.cells_per_unit)
                    units.push_back({int(j), g, c, std::min(K, c + plan.cells_per_unit), 0.0});
                if (K > 0) units.push_back({int(j), g, -1, -1, 0.0});
            }
        }
        const size_t n_splat = units.size();
        for (int path = 0; path < plan.n_paths; ++path) {
            if (raster_jobs[path].empty()) continue;
            for (size_t e = 0; e < plan.emitters.size(); ++e) {
                const Mask& m = cx.mask(path, plan.emitters[e].group);
                if (plan.emitters[e].role != 1 && m.count() > 0)
                    units.push_back({path, plan.emitters[e].group, long(e), 0,
                                     detail::raster_cost(m, raster_jobs[path].size())});
            }
        }
        std::vector<int> owner = detail::assign_units(units, n_splat, threads);
        total = n_pre + long(units.size());
        std::vector<Rasteriser> rasterisers(threads);
        run_phase(long(units.size()), &owner, [&](ThreadState& st, long u) {
            const Unit& w = units[u];
            if (size_t(u) >= n_splat)
                rasterisers[&st - states.data()].run(cx, st, raster_jobs[w.job], size_t(w.c0));
            else if (w.c0 < 0)
                splat_sparse(cx, st, w.job, w.group);
            else
                splat_cells(cx, st, w.job, w.group, w.c0, w.c1);
        });
    }
    if (error) std::rethrow_exception(error);
    if (cancel) throw Cancelled();
    RenderOutput out;
    out.threads = threads;
    const double t_sum = now_ns();
    const int W = plan.grid.width, H = plan.grid.height;
    for (int l = 0; l < plan.n_layers; ++l) out.layers.emplace_back(size_t(W) * H * 3);
    split_range(size_t(H), threads, [&](size_t y0, size_t y1) {  // (rows are independent)
        for (int l = 0; l < plan.n_layers; ++l)
            detail::sum_layer_rows(states, l, W, int(y0), int(y1), out.layers[l].data());
    });
    out.accumulate_seconds += (now_ns() - t_sum) * 1e-9;
    out.counters.assign(plan.jobs.size(), {});
    for (const auto& s : states) {
        for (size_t j = 0; j < plan.jobs.size(); ++j) {
            JobCounters& c = out.counters[j];
            const JobCounters& t = s.counters[j];
            c.evaluated += t.evaluated;
            c.landed += t.landed;
            c.prepass += t.prepass;
            c.outside += t.outside;
            c.triangles += t.triangles;
            c.splats += t.splats;
            c.pixels += t.pixels;
        }
        out.kernel_seconds += s.kernel_ns * 1e-9;
        out.raster_seconds += s.raster_ns * 1e-9;
        out.accumulate_seconds += s.accum_ns * 1e-9;
        out.prepass_seconds += s.prepass_ns * 1e-9;
        out.tree_seconds += s.tree_ns * 1e-9;
        out.busy_seconds += s.busy_ns * 1e-9;
        out.busiest_seconds = std::max(out.busiest_seconds, s.busy_ns * 1e-9);
    }
    for (int p = 0; p < plan.n_paths; ++p)
        for (int g = 0; g < groups; ++g) out.kept_cells.push_back(cx.mask(p, g).count());
    return out;
}

}  // namespace flaregen_render
