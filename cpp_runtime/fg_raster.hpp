// The raster method: noise-free ghosts by rasterising a kernel-mapped pupil grid. Plain C++.
//
// Per (job, emitter), the pupil region the pre-pass kept is covered by its coarse cells,
// which a quadtree refines where a cell's sensor image is large, bent (its centre leaves the
// corners' mean by more than a fraction of a pixel), where the irradiance is not linear
// across it, or where an edge crosses it (a blade of the iris at some stop crossing, a
// vignetting rim, the domain disc, a fold of the map, a ray that fails). Each cell's
// corners and centre are one kernel evaluation each. The quadtree is balanced 2:1 and each
// leaf is cut into a fan of triangles from its centre through its corners and the midpoints
// its finer neighbours created, so the triangulation has no cracks.
//
// Each leaf's triangles are rasterised into the job's mono tile (fg_triangle.hpp), which is
// folded into the thread's layer image through the job's colour weights.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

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

class Rasteriser {
public:
    // Rasterise job j for emitter e into the thread's layer image.
    void run(Context& cx, ThreadState& st, int j, size_t e);

private:
    // vertex store (per job and emitter)
    std::vector<int> lx_, ly_;           // lattice coordinates
    size_t evaluated_ = 0;               // vertices evaluated so far
    std::vector<uint32_t> finite_;       // per ray of the packet: every output finite
    // image pixel coordinates, irradiance shape, power weight (the Lambert cosine times the
    // angle-dependent reflectance)
    std::vector<double> fx_, fy_, rho_, cos_;
    std::vector<double> iris_;           // with an iris texture: n_iris (x, y) per vertex
    std::vector<char> ok_;               // finite outputs
    std::vector<double> cons_;           // constraint values, n_cons per vertex
    std::vector<int> pending_;
    detail::LatticeMap map_;
    // the quadtree's cells and their vertices (corners, then the centre), kept from job to
    // job so that their storage is not allocated per job
    using Verts = std::array<int, 5>;
    std::vector<detail::Cell> level_, next_, leaves_, kept_, split_;
    std::vector<Verts> verts_, next_verts_, leaf_verts_, kept_verts_, split_verts_;
    std::vector<char> checked_, kept_checked_;
    MonoTile tile_;                      // the job's accumulation
    int n_out_ = 0, n_cons_ = 0, levels_ = 0, n_iris_ = 0;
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
    void evaluate_pending(Context& cx, ThreadState& st, int j, const Emitter& em);
    bool needs_split(const Context& cx, const detail::Cell& c, int v[5], bool* cull) const;
    int size_of(int level) const { return 1 << (levels_ + 1 - level); }
};

inline void Rasteriser::evaluate_pending(Context& cx, ThreadState& st, int j, const Emitter& em) {
    const Plan& p = cx.plan;
    const Job& job = p.jobs[j];
    auto ev = cx.make_evaluator(job);
    const size_t base = evaluated_;
    const size_t total = lx_.size();
    evaluated_ = total;
    fx_.resize(total);
    fy_.resize(total);
    rho_.resize(total);
    cos_.resize(total);
    ok_.resize(total);
    cons_.resize(total * n_cons_);
    iris_.resize(total * 2 * n_iris_);
    const double inv = 1.0 / p.grid.pixel_mm, px2 = p.grid.pixel_mm * p.grid.pixel_mm;
    const double cxp = 0.5 * p.grid.width, cyp = 0.5 * p.grid.height;
    for (size_t s = base; s < total; s += size_t(pk_.capacity)) {
        pk_.size = long(std::min(total - s, size_t(pk_.capacity)));
        for (long r = 0; r < pk_.size; ++r) {
            pk_.in[0][r] = float(origin_x_ + lx_[s + r] * step_mm_);
            pk_.in[1][r] = float(origin_y_ + ly_[s + r] * step_mm_);
            pk_.in[2][r] = float(em.dx);
            pk_.in[3][r] = float(em.dy);
            if (job.n_inputs > 4) pk_.in[4][r] = float(job.wavelength_nm);
        }
        cx.evaluate(st, *ev, pk_);
        st.counters[j].evaluated += pk_.size;
        finite_.assign(size_t(pk_.size), 1u);
        for (int o = 0; o < n_out_; ++o) {  // output by output: contiguous, vectorised
            // finite: the exponent bits are not all ones (an integer test, which vectorises
            // where std::isfinite on floats did not)
            const float* __restrict col = pk_.out[o];
            uint32_t* __restrict f = finite_.data();
            for (long r = 0; r < pk_.size; ++r) {
                uint32_t bits;
                std::memcpy(&bits, col + r, sizeof bits);
                f[r] &= uint32_t((bits & 0x7f800000u) != 0x7f800000u);
            }
        }
        for (long r = 0; r < pk_.size; ++r) {
            const size_t v = s + r;
            ok_[v] = finite_[r] != 0u;
            fx_[v] = pk_.out[job.out_x][r] * inv + cxp;
            fy_[v] = -pk_.out[job.out_y][r] * inv + cyp;
            double cosine = 1.0;
            if (p.lambert) {
                const double dx = pk_.out[job.out_dx][r], dy = pk_.out[job.out_dy][r];
                cosine = std::sqrt(std::max(0.0, 1.0 - dx * dx - dy * dy));
            }
            cosine *= cx.reflectance.at(job, pk_.out.data(), r);
            cos_[v] = cosine;
            rho_[v] = 1.0;
            if (job.jac >= 0) {
                const double det = double(pk_.out[job.jac][r]) * pk_.out[job.jac + 3][r] -
                                   double(pk_.out[job.jac + 1][r]) * pk_.out[job.jac + 2][r];
                rho_[v] = cosine * px2 / std::max(std::fabs(det), 1e-30);
                ok_[v] &= std::isfinite(det);
            }
            cx.aperture.constraints(job, pk_.in.data(), pk_.out.data(), r, &cons_[v * n_cons_]);
            if (n_iris_ > 0)
                cx.aperture.iris_points(job, pk_.in.data(), pk_.out.data(), r,
                                        &iris_[v * 2 * n_iris_]);
        }
    }
    pending_.clear();
}

// Whether cell c (vertices: 4 corners, then the centre) is refined; *cull when it cannot
// contribute (outside some constraint everywhere, or off the image).
inline bool Rasteriser::needs_split(const Context& cx, const detail::Cell& c, int v[5],
                                    bool* cull) const {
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

inline void Rasteriser::run(Context& cx, ThreadState& st, int j, size_t e) {
    const double t_run = now_ns(), kernel_before = st.kernel_ns;
    const Plan& p = cx.plan;
    const Job& job = p.jobs[j];
    const Emitter& em = p.emitters[e];
    const double weight = cx.emitter_weight(job, e);
    if (!(weight > 0.0)) return;
    const Mask& m = cx.mask(job.path_id, em.group);
    if (m.count() == 0) return;
    const int fine = p.prepass.fine;
    levels_ = p.raster.max_depth;
    const int unit = 1 << (levels_ + 1);  // lattice steps per coarse cell
    step_mm_ = m.cell * fine / double(unit);
    origin_x_ = m.x0;
    origin_y_ = m.y0;
    n_out_ = job.n_outputs;
    n_cons_ = cx.aperture.count(job);
    n_iris_ = cx.aperture.textured() ? (p.iris.has_stop ? job.n_stops : 1) : 0;
    lx_.clear();
    ly_.clear();
    evaluated_ = 0;
    pending_.clear();
    if (pk_.capacity != p.packet || int(pk_.in.size()) != job.n_inputs ||
        int(pk_.out.size()) != job.n_outputs)
        pk_.reset(job.n_inputs, job.n_outputs, p.packet);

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
        evaluate_pending(cx, st, j, em);
        next_.clear();
        next_verts_.clear();
        for (size_t i = 0; i < level.size(); ++i) {
            const auto& c = level[i];
            bool cull = false;
            if (needs_split(cx, c, verts[i].data(), &cull)) {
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
        if (!pending_.empty()) evaluate_pending(cx, st, j, em);
        leaves.swap(kept_);
        leaf_verts.swap(kept_verts_);
        checked.swap(kept_checked_);
        limit = split_.empty() ? 0 : finest;
    }
    if (cx.cancelled()) return;  // (vertices made for the next level are not evaluated)
    // the job's tile: the bounding box of its leaves' images
    double lo_x = 1e300, hi_x = -1e300, lo_y = 1e300, hi_y = -1e300;
    for (const auto& lv : leaf_verts)
        for (int v : lv)
            if (ok_[v]) {
                lo_x = std::min(lo_x, fx_[v]);
                hi_x = std::max(hi_x, fx_[v]);
                lo_y = std::min(lo_y, fy_[v]);
                hi_y = std::max(hi_y, fy_[v]);
            }
    st.tree_ns += now_ns() - t_run - (st.kernel_ns - kernel_before);
    if (!tile_.reset(lo_x, hi_x, lo_y, hi_y, p.grid.width, p.grid.height)) return;
    // fans of triangles from each leaf's centre
    const double t0 = now_ns();
    const JobVertices view{lx_.data(),  ly_.data(), step_mm_,     fx_.data(),   fy_.data(),
                           rho_.data(), cos_.data(), ok_.data(),  cons_.data(), n_cons_,
                           iris_.data(), n_iris_};
    TriangleRaster triangle(cx, view, weight, job.jac >= 0, tile_, st.counters[j]);
    for (size_t i = 0; i < leaves.size(); ++i) {
        if (cx.cancelled()) break;
        const auto& c = leaves[i];
        const auto& lv = leaf_verts[i];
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
            triangle(ring[0], ring[1], ring[2]);
            triangle(ring[0], ring[2], ring[3]);
            continue;
        }
        for (int k = 0; k < n; ++k) triangle(centre, ring[k], ring[(k + 1) % n]);
    }
    const double t1 = now_ns();
    st.raster_ns += t1 - t0;
    tile_.fold(cx.raster_image(st, job), cx.colour(job));
    st.accum_ns += now_ns() - t1;
}

}  // namespace flaregen_render
