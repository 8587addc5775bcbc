// The raster method: noise-free ghosts by rasterising a kernel-mapped pupil grid. Plain C++.
//
// Per (path, emitter), the pupil region the pre-pass kept is covered by its coarse cells,
// which one quadtree, shared by the path's wavelengths, refines where a cell's sensor image
// at one of the deciding wavelengths (the path's probe jobs: first, middle and last; every
// image moves smoothly with the wavelength) is large, bent (its centre leaves the
// corners' mean by more than a fraction of a pixel), where the irradiance is not linear
// across it, or where an edge crosses it (a blade of the iris at some stop crossing, a
// vignetting rim, the domain disc, a fold of the map, a ray that fails). Each cell's
// corners and centre are one kernel evaluation each. The quadtree is balanced 2:1 and each
// leaf is cut into a fan of triangles from its centre through its corners and the midpoints
// its finer neighbours created, so the triangulation has no cracks.
//
// The tree's vertices are evaluated at every wavelength; the triangles are then rasterised
// (fg_triangle.hpp) each at every wavelength in turn, straight into the thread's layer image
// through the jobs' colour weights: the wavelengths' images of a triangle nearly coincide,
// so the layer's pixels stay in cache across the wavelengths, where a wavelength after
// another would stream the layer through the cache each time.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include "fg_buffer.hpp"
#include "fg_context.hpp"
#include "fg_lattice.hpp"
#include "fg_triangle.hpp"

namespace flaregen_render {

namespace detail {

struct Cell {
    int level, ix, iy;  // lower-left lattice corner; size 2^(levels - level) lattice steps
};

inline double len(double x, double y) { return std::sqrt(x * x + y * y); }

}  // namespace detail

using detail::len;

// One wavelength's (job's) vertex attributes, evaluated in vertex order.
struct WaveVertices {
    int job = -1;
    double weight = 0.0;   // the emitter's power at the job's wavelength
    bool decides = false;  // its cells' criteria shape the shared quadtree
    size_t evaluated = 0;  // vertices evaluated so far
    std::unique_ptr<Evaluator> ev;
    // image pixel coordinates, irradiance shape, power weight (the Lambert cosine times the
    // angle-dependent reflectance), finite outputs, constraint values (n_cons per vertex),
    // with an iris texture n_iris (x, y) per vertex; each written as it grows
    Buffer<double> fx, fy, rho, cos, cons, iris;
    Buffer<char> ok;
};

class Rasteriser {
public:
    // Rasterise the jobs `jobs` of one path (its wavelengths) for emitter e, each into the
    // thread's image of its layer.
    void run(Context& cx, ThreadState& st, const std::vector<int>& jobs, size_t e);

private:
    std::vector<int> lx_, ly_;           // the shared vertices' lattice coordinates
    std::vector<uint32_t> finite_;       // per ray of the packet: every output finite
    std::vector<WaveVertices> waves_;
    std::vector<int> pending_;
    std::vector<int> used_;              // the vertices the leaves' triangles use, in order
    std::vector<char> is_used_;
    std::vector<int> ids_;               // the vertices of the packet being evaluated
    std::vector<double> cons_, cosine_, rho_;  // their constraint values, weights, densities
    detail::LatticeMap map_;
    // the quadtree's cells and their vertices (corners, then the centre), kept from run to
    // run so that their storage is not allocated per run
    using Verts = std::array<int, 5>;
    std::vector<detail::Cell> level_, next_, leaves_, kept_, split_;
    std::vector<Verts> verts_, next_verts_, leaf_verts_, kept_verts_, split_verts_;
    std::vector<char> checked_, kept_checked_;
    // the leaves' fans: triangles (a, b, c, -1), and (r0, r1, r2, r3) for a leaf's two
    // triangles (r0, r1, r2), (r0, r2, r3) where it has no finer neighbour
    std::vector<std::array<int, 4>> triangles_;
    std::vector<char> started_;  // per landed wave: whether the current quad is set up
    MonoTile tile_;                      // a job's splats, summed before they are folded
    std::vector<JobVertices> views_;     // per wave: its vertices, as the triangles see them
    std::vector<LayerTarget> targets_;   // per wave: its accumulation
    std::vector<WaveVertices*> landed_;  // the waves rasterised (views_, targets_ in order)
    int n_cons_ = 0, levels_ = 0, n_iris_ = 0;
    double step_mm_ = 0.0, origin_x_ = 0.0, origin_y_ = 0.0;
    Packet pk_;

    int vertex(int ix, int iy) {
        bool added = false;
        const int v = map_.insert(ix, iy, int(lx_.size()), &added);
        if (added) {
            lx_.push_back(ix);
            ly_.push_back(iy);
            pending_.push_back(v);
        }
        return v;
    }
    // A new vertex that no lookup by lattice point asks for: a cell's centre (lookups ask for
    // points on cells' edges, and a cell's children take its centre from its vertices).
    int fresh(int ix, int iy) {
        lx_.push_back(ix);
        ly_.push_back(iy);
        pending_.push_back(int(lx_.size()) - 1);
        return int(lx_.size()) - 1;
    }
    // The vertices of child q (x offset q & 1, y offset q >> 1) of cell c with vertices pv,
    // created in the order corners then centre: the parent's corners and centre are reused,
    // its edges' midpoints looked up (a neighbour may have made them).
    Verts child_vertices(const detail::Cell& c, const Verts& pv, int q) {
        const int h = size_of(c.level) / 2, bx = q & 1, by = q >> 1;
        Verts out;
        for (int k = 0; k < 4; ++k) {
            const int gx = bx + (k & 1), gy = by + (k >> 1);  // on the parent's 3 x 3 points
            if (gx != 1 && gy != 1) out[k] = pv[gx / 2 + 2 * (gy / 2)];
            else if (gx == 1 && gy == 1) out[k] = pv[4];
            else out[k] = vertex(c.ix + gx * h, c.iy + gy * h);
        }
        out[4] = fresh(c.ix + bx * h + h / 2, c.iy + by * h + h / 2);
        return out;
    }
    void evaluate(Context& cx, ThreadState& st, WaveVertices& w, const Emitter& em,
                  const std::vector<int>* used = nullptr);
    void evaluate_packet(Context& cx, ThreadState& st, WaveVertices& w, const Emitter& em,
                         size_t size);
    void list_used();
    void evaluate_pending(Context& cx, ThreadState& st, const Emitter& em);
    bool needs_split(const Context& cx, const WaveVertices& w, const detail::Cell& c,
                     const int v[5], bool* cull) const;
    bool split(const Context& cx, const detail::Cell& c, const int v[5], bool* cull) const;
    void build_tree(Context& cx, ThreadState& st, const Mask& m, const Emitter& em);
    void make_triangles();
    void rasterise(Context& cx, ThreadState& st);
    bool lands(const Context& cx, const WaveVertices& w) const;
    int size_of(int level) const { return 1 << (levels_ + 1 - level); }
};

// Evaluate wave w at the vertices it has not seen; with `used` (the vertices the triangles
// need, in increasing order, for a wave that has seen none) only at those.
//
// A kernel evaluates the rays of a packet but its last (size % lanes) one by one, and the
// two paths may round differently: a vertex's attributes depend on its place in a packet.
// Every vertex keeps the place class it had when all were evaluated in packets of
// p.packet: the used vertices before the last packet go in packets padded to a multiple
// of 16 rays (all in vector code, as they were in full packets, for any lane count up to
// 16 that divides p.packet), and the last packet is evaluated as it was, whole.
inline void Rasteriser::evaluate(Context& cx, ThreadState& st, WaveVertices& w,
                                 const Emitter& em, const std::vector<int>* used) {
    const Plan& p = cx.plan;
    const Job& job = p.jobs[w.job];
    const size_t total = lx_.size(), base = w.evaluated;
    if (base >= total) return;
    w.evaluated = total;
    w.fx.resize(total);
    w.fy.resize(total);
    w.rho.resize(total);
    w.cos.resize(total);
    w.ok.resize(total);
    w.cons.resize(total * n_cons_);
    w.iris.resize(total * 2 * n_iris_);
    if (pk_.capacity != p.packet || int(pk_.in.size()) != job.n_inputs ||
        int(pk_.out.size()) != job.n_outputs)
        pk_.reset(job.n_inputs, job.n_outputs, p.packet);
    const size_t cap = size_t(pk_.capacity);
    size_t s = base;
    if (used && base == 0 && cap % 16 == 0) {
        const size_t last = (total - 1) / cap * cap;  // the last packet's first vertex
        ids_.clear();
        for (int v : *used) {
            if (size_t(v) >= last) break;
            ids_.push_back(v);
            if (ids_.size() == cap) {
                evaluate_packet(cx, st, w, em, ids_.size());
                ids_.clear();
            }
        }
        if (!ids_.empty()) evaluate_packet(cx, st, w, em, (ids_.size() + 15) / 16 * 16);
        s = last;
    }
    for (; s < total; s += cap) {
        ids_.clear();
        for (size_t v = s; v < std::min(total, s + cap); ++v) ids_.push_back(int(v));
        evaluate_packet(cx, st, w, em, ids_.size());
    }
}

// Evaluate wave w at the vertices ids_, in a packet of `size` rays (the last vertex repeated).
inline void Rasteriser::evaluate_packet(Context& cx, ThreadState& st, WaveVertices& w,
                                        const Emitter& em, size_t size) {
    const Plan& p = cx.plan;
    const Job& job = p.jobs[w.job];
    const double inv = 1.0 / p.grid.pixel_mm, px2 = p.grid.pixel_mm * p.grid.pixel_mm;
    const double cxp = 0.5 * p.grid.width, cyp = 0.5 * p.grid.height;
    const long n = long(ids_.size());
    pk_.size = long(size);
    for (long r = 0; r < pk_.size; ++r) {
        const int v = ids_[std::min(r, n - 1)];
        pk_.in[0][r] = float(origin_x_ + lx_[v] * step_mm_);
        pk_.in[1][r] = float(origin_y_ + ly_[v] * step_mm_);
        pk_.in[2][r] = float(em.dx);
        pk_.in[3][r] = float(em.dy);
        if (job.n_inputs > 4) pk_.in[4][r] = float(job.wavelength_nm);
    }
    cx.evaluate(st, *w.ev, pk_);
    st.counters[w.job].evaluated += n;
    finite_.assign(size_t(n), 1u);
    for (int o = 0; o < job.n_outputs; ++o) {  // output by output: contiguous, vectorised
        // finite: the exponent bits are not all ones (an integer test, which vectorises
        // where std::isfinite on floats did not)
        const float* __restrict col = pk_.out[o];
        uint32_t* __restrict f = finite_.data();
        for (long r = 0; r < n; ++r) {
            uint32_t bits;
            std::memcpy(&bits, col + r, sizeof bits);
            f[r] &= uint32_t((bits & 0x7f800000u) != 0x7f800000u);
        }
    }
    // the power weight (Lambert cosine times reflectance) and the density, ray by ray in
    // loops of their own (the square roots and divisions vectorise)
    cosine_.assign(size_t(n), 1.0);
    rho_.assign(size_t(n), 1.0);
    double* __restrict cosine = cosine_.data();
    double* __restrict rho = rho_.data();
    uint32_t* __restrict finite = finite_.data();
    if (p.lambert) {
        const float* __restrict odx = pk_.out[job.out_dx];
        const float* __restrict ody = pk_.out[job.out_dy];
        for (long r = 0; r < n; ++r) {
            const double dx = odx[r], dy = ody[r];
            cosine[r] = std::sqrt(std::max(0.0, 1.0 - dx * dx - dy * dy));
        }
    }
    for (long r = 0; r < n; ++r) cosine[r] *= cx.reflectance.at(job, pk_.out.data(), r);
    if (job.jac >= 0) {
        const float* __restrict j0 = pk_.out[job.jac];
        const float* __restrict j1 = pk_.out[job.jac + 1];
        const float* __restrict j2 = pk_.out[job.jac + 2];
        const float* __restrict j3 = pk_.out[job.jac + 3];
        for (long r = 0; r < n; ++r) {
            const double det = double(j0[r]) * j3[r] - double(j1[r]) * j2[r];
            rho[r] = cosine[r] * px2 / std::max(std::fabs(det), 1e-30);
            finite[r] &= uint32_t(std::fabs(det) <= std::numeric_limits<double>::max());
        }
    }
    for (long r = 0; r < n; ++r) {
        const size_t v = size_t(ids_[r]);
        w.ok[v] = finite[r] != 0u;
        w.fx[v] = pk_.out[job.out_x][r] * inv + cxp;
        w.fy[v] = -pk_.out[job.out_y][r] * inv + cyp;
        w.cos[v] = cosine[r];
        w.rho[v] = rho[r];
        if (n_iris_ > 0)
            cx.aperture.iris_points(job, pk_.in.data(), pk_.out.data(), r,
                                    &w.iris[v * 2 * n_iris_]);
    }
    // the constraint values, straight into place when the vertices are consecutive
    const bool consecutive = ids_[n - 1] - ids_[0] == n - 1;
    double* cons = consecutive ? &w.cons[size_t(ids_[0]) * n_cons_]
                               : (cons_.resize(size_t(n) * n_cons_), cons_.data());
    cx.aperture.constraints(job, pk_.in.data(), pk_.out.data(), n, cons, n_cons_);
    if (!consecutive)
        for (long r = 0; r < n; ++r)
            std::copy_n(cons + r * n_cons_, n_cons_, &w.cons[size_t(ids_[r]) * n_cons_]);
}

// Evaluate the deciding wavelengths at the vertices made since the last call.
inline void Rasteriser::evaluate_pending(Context& cx, ThreadState& st, const Emitter& em) {
    for (auto& w : waves_)
        if (w.decides) evaluate(cx, st, w, em);
    pending_.clear();
}

// Whether cell c (vertices: 4 corners, then the centre) is refined; *cull when it cannot
// contribute (outside some constraint everywhere, or off the image).
inline bool Rasteriser::needs_split(const Context& cx, const WaveVertices& w,
                                    const detail::Cell& c, const int v[5], bool* cull) const {
    const Buffer<double>&fx_ = w.fx, &fy_ = w.fy, &rho_ = w.rho, &cons_ = w.cons;
    const Buffer<char>& ok_ = w.ok;
    const RasterConfig& rc = cx.plan.raster;
    *cull = false;
    const bool deepest = c.level >= levels_;
    for (int i = 0; i < 5; ++i)
        if (!ok_[v[i]]) {
            *cull = deepest;
            return !deepest;
        }
    double extent = 0.0;  // the longest side or diagonal of the cell's image
    for (int a = 0; a < 4; ++a)
        for (int b = a + 1; b < 4; ++b)
            extent = std::max(extent, len(fx_[v[a]] - fx_[v[b]], fy_[v[a]] - fy_[v[b]]));
    const double W = cx.plan.grid.width, H = cx.plan.grid.height;
    double lo_x = 1e300, hi_x = -1e300, lo_y = 1e300, hi_y = -1e300;
    for (int i = 0; i < 5; ++i) {
        lo_x = std::min(lo_x, fx_[v[i]]);
        hi_x = std::max(hi_x, fx_[v[i]]);
        lo_y = std::min(lo_y, fy_[v[i]]);
        hi_y = std::max(hi_y, fy_[v[i]]);
    }
    const double pad = 1.0 + extent;  // the cell's image may bulge past its sample points
    if (hi_x < -pad || lo_x > W + pad || hi_y < -pad || lo_y > H + pad) {
        *cull = true;
        return false;
    }
    double inv_dist[10];  // 1 / distance (pixels) of each pair of samples; 0 when they meet
    bool have_dist = false;  // computed for the first constraint that is positive somewhere
    // Edges: a sample is inside when every constraint is <= 0 there. A cell whose samples
    // disagree is crossed by the boundary; a cell outside everywhere is culled once one
    // constraint surely excludes all of it (its values over its gradient exceed the cell's
    // size), or once it is small.
    bool inside[5] = {true, true, true, true, true};
    bool excluded = false, bent_edge = false;
    for (int k = 0; k < n_cons_; ++k) {
        double val[5], lo = 1e300, hi = -1e300;
        for (int i = 0; i < 5; ++i) {
            val[i] = cons_[size_t(v[i]) * n_cons_ + k];
            lo = std::min(lo, val[i]);
            hi = std::max(hi, val[i]);
            inside[i] &= val[i] <= 0.0;
        }
        if (lo <= 0.0 && hi <= 0.0) continue;
        if (!have_dist) {
            for (int i = 1, n = 0; i < 5; ++i)
                for (int q = 0; q < i; ++q, ++n) {
                    const double d = len(fx_[v[i]] - fx_[v[q]], fy_[v[i]] - fy_[v[q]]);
                    inv_dist[n] = d > 1e-9 ? 1.0 / d : 0.0;
                }
            have_dist = true;
        }
        double gradient = 0.0;  // the constraint's change per pixel among the samples
        for (int i = 1, n = 0; i < 5; ++i)
            for (int q = 0; q < i; ++q, ++n)
                gradient = std::max(gradient, std::fabs(val[i] - val[q]) * inv_dist[n]);
        if (lo > 0.0 && (gradient == 0.0 || lo / gradient > 0.5 * extent + 1.0)) excluded = true;
        if (lo <= 0.0 && gradient > 0.0) {  // this edge crosses: is it straight across the cell?
            const double mean = 0.25 * (val[0] + val[1] + val[2] + val[3]);
            bent_edge |= std::fabs(val[4] - mean) / gradient > rc.max_bend_px;
        }
    }
    const int n_in = inside[0] + inside[1] + inside[2] + inside[3] + inside[4];
    if (excluded || (n_in == 0 && (deepest || extent <= rc.outside_cell_px))) {
        *cull = true;
        return false;
    }
    // a bent edge, or a cell that different constraints cut at all its samples, is refined
    // (a straight edge is not: the triangles interpolate its distance per pixel)
    const bool crossing = bent_edge || n_in == 0;
    if (deepest) return false;
    if (extent > rc.max_cell_px) return true;
    // a cell whose triangles would be splatted (image area under splat_area_px) is split until
    // its image spans at most splat_cell_px, so that every pixel gathers several splats and
    // the lattice of centroids leaves no moire on a small ghost
    if (extent > rc.splat_cell_px && extent * extent < 4.0 * rc.splat_area_px) return true;
    const double mx = 0.25 * (fx_[v[0]] + fx_[v[1]] + fx_[v[2]] + fx_[v[3]]);
    const double my = 0.25 * (fy_[v[0]] + fy_[v[1]] + fy_[v[2]] + fy_[v[3]]);
    if (len(fx_[v[4]] - mx, fy_[v[4]] - my) > rc.max_bend_px) return true;
    const double rho_mean = 0.25 * (rho_[v[0]] + rho_[v[1]] + rho_[v[2]] + rho_[v[3]]);
    if (std::fabs(rho_[v[4]] - rho_mean) > rc.max_density * rho_[v[4]]) {
        if (extent > 0.25) return true;  // below a quarter pixel, linear is close enough
    }
    if (crossing && extent > rc.edge_cell_px) return true;
    return false;
}

// Whether cell c is refined for the shared tree: when one deciding wavelength refines it;
// *cull when every deciding wavelength culls it.
inline bool Rasteriser::split(const Context& cx, const detail::Cell& c, const int v[5],
                              bool* cull) const {
    bool all_cull = true;
    for (const auto& w : waves_) {
        if (!w.decides) continue;
        bool one = false;
        if (needs_split(cx, w, c, v, &one)) {
            *cull = false;
            return true;
        }
        all_cull &= one;
    }
    *cull = all_cull;
    return false;
}

inline void Rasteriser::run(Context& cx, ThreadState& st, const std::vector<int>& jobs,
                            size_t e) {
    const double t_run = now_ns(), kernel_before = st.kernel_ns;
    const Plan& p = cx.plan;
    const Emitter& em = p.emitters[e];
    waves_.resize(jobs.size());
    size_t n = 0;
    bool any_probe = false;
    for (int j : jobs) {
        const double weight = cx.emitter_weight(p.jobs[j], e);
        if (!(weight > 0.0)) continue;
        WaveVertices& w = waves_[n++];
        w.job = j;
        w.weight = weight;
        w.decides = p.jobs[j].probe;
        any_probe |= w.decides;
        w.evaluated = 0;
        w.ev = cx.make_evaluator(p.jobs[j]);
    }
    waves_.resize(n);
    if (n == 0) return;
    for (auto& w : waves_) w.decides |= !any_probe;  // without probes, every wavelength decides
    const Job& first = p.jobs[waves_[0].job];
    const Mask& m = cx.mask(first.path_id, em.group);
    if (m.count() == 0) return;
    n_cons_ = cx.aperture.count(first);
    for (const auto& w : waves_)
        if (cx.aperture.count(p.jobs[w.job]) != n_cons_ || p.jobs[w.job].path_id != first.path_id)
            throw std::logic_error("raster: the jobs of one run must be one path's wavelengths");
    n_iris_ = cx.aperture.textured() ? (p.iris.has_stop ? first.n_stops : 1) : 0;
    build_tree(cx, st, m, em);
    if (cx.cancelled()) return;  // (vertices made for the next level are not evaluated)
    make_triangles();
    list_used();
    st.tree_ns += now_ns() - t_run - (st.kernel_ns - kernel_before);
    for (auto& w : waves_) {
        if (cx.cancelled()) return;
        const double t0 = now_ns(), k0 = st.kernel_ns;
        evaluate(cx, st, w, em, &used_);  // the wavelengths that did not decide
        st.tree_ns += now_ns() - t0 - (st.kernel_ns - k0);
    }
    rasterise(cx, st);
}

// The shared quadtree over the mask's coarse cells (leaves_, leaf_verts_), balanced 2:1.
inline void Rasteriser::build_tree(Context& cx, ThreadState& st, const Mask& m,
                                   const Emitter& em) {
    const Plan& p = cx.plan;
    levels_ = p.raster.max_depth;
    const int unit = 1 << (levels_ + 1);  // lattice steps per coarse cell
    step_mm_ = m.cell * p.prepass.fine / double(unit);
    origin_x_ = m.x0;
    origin_y_ = m.y0;
    lx_.clear();
    ly_.clear();
    pending_.clear();
    // coarse cells holding a kept fine cell
    std::vector<detail::Cell>& level = level_;
    std::vector<Verts>& verts = verts_;
    level.clear();
    verts.clear();
    for (size_t r = 0; r < m.roots.size(); r += 2)
        level.push_back({0, m.roots[r] * unit, m.roots[r + 1] * unit});
    map_.clear(level.size() * 8 + 64);  // it grows as the quadtree refines
    for (const auto& c : level) {
        const int s = size_of(c.level), h = s / 2;
        verts.push_back({vertex(c.ix, c.iy), vertex(c.ix + s, c.iy), vertex(c.ix, c.iy + s),
                         vertex(c.ix + s, c.iy + s), fresh(c.ix + h, c.iy + h)});
    }
    std::vector<detail::Cell>& leaves = leaves_;
    std::vector<Verts>& leaf_verts = leaf_verts_;
    leaves.clear();
    leaf_verts.clear();
    while (!level.empty() && !cx.cancelled()) {
        evaluate_pending(cx, st, em);
        next_.clear();
        next_verts_.clear();
        for (size_t i = 0; i < level.size(); ++i) {
            const auto& c = level[i];
            bool cull = false;
            if (split(cx, c, verts[i].data(), &cull)) {
                const int h = size_of(c.level) / 2;
                for (int q = 0; q < 4; ++q) {
                    next_.push_back({c.level + 1, c.ix + (q & 1) * h, c.iy + (q >> 1) * h});
                    next_verts_.push_back(child_vertices(c, verts[i], q));
                }
            } else if (!cull) {
                leaves.push_back(c);
                leaf_verts.push_back(verts[i]);
            }
        }
        level.swap(next_);
        verts.swap(next_verts_);
    }
    // 2:1 balance: split a leaf whose neighbour across an edge is two or more levels finer
    // (that neighbour's grandchildren put vertices at the edge's quarter points; it made the
    // edge's midpoint too, so an edge without one is skipped). Splitting a cell of level L
    // adds vertices only at the quarter points of coarser cells, so a pass re-checks the
    // new cells and the leaves coarser than the finest cell split in the pass before.
    std::vector<char>& checked = checked_;
    checked.assign(leaves.size(), 0);
    for (int limit = levels_ + 2; limit > 0 && !cx.cancelled();) {
        int finest = -1;
        kept_.clear();
        split_.clear();
        kept_verts_.clear();
        split_verts_.clear();
        kept_checked_.clear();
        for (size_t i = 0; i < leaves.size(); ++i) {
            const auto& c = leaves[i];
            const int s = size_of(c.level);
            bool deep = false;
            if (s >= 8 && (!checked[i] || c.level < limit)) {
                const int q = s / 4, h = s / 2;
                const int mids[4][2] = {{c.ix + h, c.iy}, {c.ix + h, c.iy + s},
                                        {c.ix, c.iy + h}, {c.ix + s, c.iy + h}};
                const int pts[4][2][2] = {{{c.ix + q, c.iy}, {c.ix + 3 * q, c.iy}},
                                          {{c.ix + q, c.iy + s}, {c.ix + 3 * q, c.iy + s}},
                                          {{c.ix, c.iy + q}, {c.ix, c.iy + 3 * q}},
                                          {{c.ix + s, c.iy + q}, {c.ix + s, c.iy + 3 * q}}};
                for (int e = 0; e < 4 && !deep; ++e)
                    deep = map_.find(mids[e][0], mids[e][1]) >= 0 &&
                           (map_.find(pts[e][0][0], pts[e][0][1]) >= 0 ||
                            map_.find(pts[e][1][0], pts[e][1][1]) >= 0);
            }
            if (deep) {
                split_.push_back(c);
                split_verts_.push_back(leaf_verts[i]);
                finest = std::max(finest, c.level);
            } else {
                kept_.push_back(c);
                kept_verts_.push_back(leaf_verts[i]);
                kept_checked_.push_back(1);
            }
        }
        for (size_t i = 0; i < split_.size(); ++i) {
            const auto& c = split_[i];
            const int h = size_of(c.level) / 2;
            for (int q = 0; q < 4; ++q) {
                kept_verts_.push_back(child_vertices(c, split_verts_[i], q));
                kept_.push_back({c.level + 1, c.ix + (q & 1) * h, c.iy + (q >> 1) * h});
                kept_checked_.push_back(0);
            }
        }
        if (!pending_.empty()) evaluate_pending(cx, st, em);
        leaves.swap(kept_);
        leaf_verts.swap(kept_verts_);
        checked.swap(kept_checked_);
        limit = split_.empty() ? 0 : finest;
    }
}

// The vertices that the leaves' triangles use, in increasing order: the other vertices (of
// culled cells, and the centres of split cells and of leaves drawn as two triangles) only
// decided the tree.
inline void Rasteriser::list_used() {
    is_used_.assign(lx_.size(), 0);
    for (const auto& t : triangles_)
        for (int v : t)
            if (v >= 0) is_used_[v] = 1;
    used_.clear();
    for (size_t v = 0; v < is_used_.size(); ++v)
        if (is_used_[v]) used_.push_back(int(v));
}

// The leaves' fans of triangles from their centres, through their corners and the midpoints
// their finer neighbours made.
inline void Rasteriser::make_triangles() {
    triangles_.clear();
    for (size_t i = 0; i < leaves_.size(); ++i) {
        const auto& c = leaves_[i];
        const auto& lv = leaf_verts_[i];
        const int s = size_of(c.level), h = s / 2;
        const int centre = lv[4];
        const int mid_pts[4][2] = {{c.ix + h, c.iy}, {c.ix + s, c.iy + h},
                                   {c.ix + h, c.iy + s}, {c.ix, c.iy + h}};
        const int corner[4] = {lv[0], lv[1], lv[3], lv[2]};  // counter-clockwise
        int ring[8], n = 0;
        for (int k = 0; k < 4; ++k) {  // corners, and midpoints where a neighbour made them
            ring[n++] = corner[k];
            const int vtx = map_.find(mid_pts[k][0], mid_pts[k][1]);
            if (vtx >= 0) ring[n++] = vtx;
        }
        if (n == 4) {  // no finer neighbour: two triangles (the centre lies on their plane)
            triangles_.push_back({ring[0], ring[1], ring[2], ring[3]});
            continue;
        }
        for (int k = 0; k < n; ++k) triangles_.push_back({centre, ring[k], ring[(k + 1) % n], -1});
    }
}

// Whether some pixel of the image is within 2 of the box of wave w's finite vertices that
// the triangles use (a wave that does not land is not rasterised, nor are its triangles
// counted).
inline bool Rasteriser::lands(const Context& cx, const WaveVertices& w) const {
    double lo_x = 1e300, hi_x = -1e300, lo_y = 1e300, hi_y = -1e300;
    for (int v : used_)
        if (w.ok[v]) {
            lo_x = std::min(lo_x, w.fx[v]);
            hi_x = std::max(hi_x, w.fx[v]);
            lo_y = std::min(lo_y, w.fy[v]);
            hi_y = std::max(hi_y, w.fy[v]);
        }
    const double W = cx.plan.grid.width, H = cx.plan.grid.height;
    return lo_x <= hi_x && lo_y <= hi_y && std::floor(lo_x) - 2.0 <= W - 1.0 &&
           std::ceil(hi_x) + 2.0 >= 0.0 && std::floor(lo_y) - 2.0 <= H - 1.0 &&
           std::ceil(hi_y) + 2.0 >= 0.0;
}

// The triangles, each at every wave that lands in the waves' order, into the thread's images
// of the waves' layers; then each wave's splats.
inline void Rasteriser::rasterise(Context& cx, ThreadState& st) {
    const Plan& p = cx.plan;
    const double t_alloc = now_ns();
    views_.clear();
    targets_.clear();
    landed_.clear();
    for (WaveVertices& w : waves_) {  // (both filled before the rasters refer to them)
        if (!lands(cx, w)) continue;
        landed_.push_back(&w);
        const Job& job = p.jobs[w.job];
        views_.push_back({lx_.data(), ly_.data(), step_mm_, w.fx.data(), w.fy.data(),
                          w.rho.data(), w.cos.data(), w.ok.data(), w.cons.data(), n_cons_,
                          w.iris.data(), n_iris_});
        targets_.emplace_back(cx.raster_image(st, job), cx.colour(job),
                              &st.counters[w.job].outside);
    }
    const double t0 = now_ns();
    st.accum_ns += t0 - t_alloc;  // (the layers' images, at their first job)
    std::vector<TriangleRaster> raster;
    raster.reserve(landed_.size());
    started_.assign(landed_.size(), 0);
    for (size_t k = 0; k < landed_.size(); ++k)
        raster.emplace_back(cx, views_[k], landed_[k]->weight, p.jobs[landed_[k]->job].jac >= 0,
                            targets_[k], st.counters[landed_[k]->job]);
    for (size_t i = 0; i < triangles_.size(); ++i) {
        if ((i & 255) == 0 && cx.cancelled()) break;
        const auto& t = triangles_[i];
        if (t[3] < 0) {
            for (auto& triangle : raster) triangle(t[0], t[1], t[2]);
            continue;
        }
        // a quad's wavelengths band by band of rows, so that the rows' pixels stay in the
        // L1 cache from wavelength to wavelength (a whole quad's rows in three colour planes
        // at twelve slightly shifted wavelengths do not)
        int lo = std::numeric_limits<int>::max(), hi = std::numeric_limits<int>::min();
        for (size_t k = 0; k < raster.size(); ++k) {
            started_[k] = raster[k].start_quad(t[0], t[1], t[2], t[3]);
            if (started_[k]) {
                lo = std::min(lo, raster[k].quad_y0());
                hi = std::max(hi, raster[k].quad_y1());
            }
        }
        constexpr int kBand = 16;  // rows
        for (int y = lo; y <= hi; y += kBand)
            for (size_t k = 0; k < raster.size(); ++k)
                if (started_[k]) raster[k].quad_rows(y, y + kBand - 1);
    }
    const double t1 = now_ns();
    st.raster_ns += t1 - t0;
    for (auto& target : targets_) target.fold_splats(tile_);
    st.accum_ns += now_ns() - t1;
}

}  // namespace flaregen_render
