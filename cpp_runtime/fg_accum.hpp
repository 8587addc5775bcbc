// Accumulation into a thread's RGB layer images: a sample's (or a triangle's) energy at one
// wavelength, through that wavelength's colour weights. The splat method accumulates in
// double precision, where millions of samples meet one pixel, so energy does not drift with
// the sample count; the raster method, which adds a few triangles per pixel and job, in
// single precision, which halves its memory traffic. Every write is bounds-checked: what
// falls outside the image is counted, never written. (A per-job mono buffer over the whole
// frame folded into RGB was measured slower for the splat method: a wide ghost's fold
// touches the whole frame once per job, more than its samples do.) The raster method adds
// its triangles' spans straight into the float planes of the layer (LayerTarget), a
// triangle at every wavelength in turn, so that the layer's pixels stay in cache across the
// wavelengths (a job's mono tile folded into the layer once per job streamed the layer
// through the cache once per wavelength); its splats are summed in a mono tile and folded.
// Plain C++.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "fg_buffer.hpp"

namespace flaregen_render {

template <typename T>
class RgbImage {
public:
    void reset(int width, int height) {
        w_ = width;
        h_ = height;
        data_.assign(size_t(w_) * h_ * 3, T(0));
    }
    bool empty() const { return data_.empty(); }
    int width() const { return w_; }
    int height() const { return h_; }
    T* row(int y) { return data_.data() + size_t(y) * w_ * 3; }
    const std::vector<T>& data() const { return data_; }

    // Add energy `v` through colour weights `c` at pixel (x, y); outside, nothing is written.
    bool add(int x, int y, double v, const double* c) {
        if (x < 0 || y < 0 || x >= w_ || y >= h_) return false;
        T* p = data_.data() + (size_t(y) * w_ + x) * 3;
        p[0] += T(v * c[0]);
        p[1] += T(v * c[1]);
        p[2] += T(v * c[2]);
        return true;
    }

    // Bilinear splat at continuous pixel coordinates (fx, fy), pixel centres at integer +
    // 0.5; the parts of the footprint outside the image are dropped (and counted).
    void splat(double fx, double fy, double v, const double* c, long* outside) {
        const double gx = fx - 0.5, gy = fy - 0.5;
        if (!(std::fabs(gx) < 1e9 && std::fabs(gy) < 1e9)) {  // NaN or absurd
            ++*outside;
            return;
        }
        const int ix = int(std::floor(gx)), iy = int(std::floor(gy));
        const double ax = gx - ix, ay = gy - iy;
        bool all = true;
        all &= add(ix, iy, (1 - ax) * (1 - ay) * v, c);
        all &= add(ix + 1, iy, ax * (1 - ay) * v, c);
        all &= add(ix, iy + 1, (1 - ax) * ay * v, c);
        all &= add(ix + 1, iy + 1, ax * ay * v, c);
        if (!all) ++*outside;
    }

private:
    int w_ = 0, h_ = 0;
    std::vector<T> data_;
};

// A float RGB image as three planes (row-major each), so that folds are contiguous loops.
// Rows start on 64-byte lines (spans are added in aligned blocks of 8 floats) and are
// padded to an odd number of lines, each plane by one more line: a row stride that is a
// multiple of 256 bytes (960 floats are 15 x 256) would put a column's rows, in all three
// planes, into a quarter of the L1 cache's sets, and a triangle's rows at twelve
// wavelengths would evict one another.
class PlanarImage {
public:
    void reset(int width, int height) {
        w_ = width;
        h_ = height;
        stride_ = (size_t(w_) + 15) / 16 * 16;
        if ((stride_ / 16) % 2 == 0) stride_ += 16;
        plane_ = stride_ * h_ + 16;
        // (16 floats to align the first row on a line; a row's padding holds the lanes past
        // its last pixel that an aligned block of 8 may add zero to.) Left unset: a row is
        // zeroed, padding and all, when a writer opens it, so that a row no one draws in (most
        // of a thread's primary layer, where the light's image is a few pixels) is neither
        // written nor read.
        data_ = unset_floats(plane_ * 3 + 16);
        const size_t misaligned = reinterpret_cast<uintptr_t>(data_.get()) % 64;
        first_ = misaligned ? (64 - misaligned) / sizeof(float) : 0;
        open_.assign(size_t(std::max(h_, 0)), 0);
    }
    bool empty() const { return !data_; }
    int width() const { return w_; }
    int height() const { return h_; }
    size_t pixels() const { return size_t(w_) * h_; }
    // Rows y0..y1 (clipped to the image) opened for writing: zeroed, if they were not open.
    void open_rows(int y0, int y1) {
        for (int y = std::max(y0, 0); y <= std::min(y1, h_ - 1); ++y)
            if (!open_[size_t(y)]) {
                open_[size_t(y)] = 1;
                for (int c = 0; c < 3; ++c) std::fill_n(row(c, y), stride_, 0.0f);
            }
    }
    // Whether row y was opened (a row that was not is zero, and unset).
    bool open(int y) const { return open_[size_t(y)] != 0; }
    // Row y of channel c (width() floats), once opened.
    float* row(int c, int y) { return data_.get() + first_ + c * plane_ + y * stride_; }
    const float* row(int c, int y) const {
        return data_.get() + first_ + c * plane_ + y * stride_;
    }

private:
    int w_ = 0, h_ = 0;
    size_t stride_ = 0, plane_ = 0, first_ = 0;
    FloatArray data_;
    std::vector<char> open_;
};

// A raster job's splats summed in mono over pixels [x0, x0 + w) x [y0, y0 + h) of a W x H
// image, then folded into the layer. Each row remembers the columns written, so that the
// fold reads, and then zeroes, only those: the buffer is all zero between jobs and is kept
// from job to job.
class MonoTile {
public:
    // Cover the pixels of the image (W x H) within the box, zeroed; false if none.
    bool reset(double lo_x, double hi_x, double lo_y, double hi_y, int W, int H) {
        W_ = W;
        H_ = H;
        if (!(lo_x <= hi_x && lo_y <= hi_y)) return false;
        const double xa = std::max(0.0, std::floor(lo_x) - 2.0);
        const double xb = std::min(W - 1.0, std::ceil(hi_x) + 2.0);
        const double ya = std::max(0.0, std::floor(lo_y) - 2.0);
        const double yb = std::min(H - 1.0, std::ceil(hi_y) + 2.0);
        if (xa > xb || ya > yb) return false;
        x0_ = int(xa);
        y0_ = int(ya);
        w_ = int(xb) - x0_ + 1;
        h_ = int(yb) - y0_ + 1;
        if (data_.size() < size_t(w_) * h_) data_.resize(size_t(w_) * h_, 0.0f);
        lo_.assign(h_, w_);
        hi_.assign(h_, -1);
        return true;
    }

    // Bilinear splat as RgbImage::splat (pixel centres at integer + 0.5): the parts outside
    // the image are dropped and counted; the tile covers every pixel of the image near it.
    void splat(double fx, double fy, double v, long* outside) {
        const double gx = fx - 0.5, gy = fy - 0.5;
        if (!(std::fabs(gx) < 1e9 && std::fabs(gy) < 1e9)) {
            ++*outside;
            return;
        }
        const int ix = int(std::floor(gx)), iy = int(std::floor(gy));
        const double ax = gx - ix, ay = gy - iy;
        bool all = true;
        all &= add(ix, iy, (1 - ax) * (1 - ay) * v);
        all &= add(ix + 1, iy, ax * (1 - ay) * v);
        all &= add(ix, iy + 1, (1 - ax) * ay * v);
        all &= add(ix + 1, iy + 1, ax * ay * v);
        if (!all) ++*outside;
    }

    // layer += tile x colour weights c; the tile is zero afterwards.
    void fold(PlanarImage& layer, const double* c) {
        const float w[3] = {float(c[0]), float(c[1]), float(c[2])};
        for (int y = 0; y < h_; ++y) {
            const int lo = lo_[y], n = hi_[y] - lo + 1;
            if (n <= 0) continue;
            layer.open_rows(y0_ + y, y0_ + y);
            float* __restrict t = data_.data() + size_t(y) * w_ + lo;
            float* __restrict r = layer.row(0, y0_ + y) + x0_ + lo;
            float* __restrict g = layer.row(1, y0_ + y) + x0_ + lo;
            float* __restrict b = layer.row(2, y0_ + y) + x0_ + lo;
            for (int x = 0; x < n; ++x) {  // the three planes in one pass, the tile zeroed
                const float v = t[x];
                r[x] += v * w[0];
                g[x] += v * w[1];
                b[x] += v * w[2];
                t[x] = 0.0f;
            }
        }
    }

private:
    bool add(int x, int y, double v) {
        if (x < 0 || y < 0 || x >= W_ || y >= H_) return false;
        if (x < x0_ || y < y0_ || x >= x0_ + w_ || y >= y0_ + h_) return false;  // (never)
        data_[size_t(y - y0_) * w_ + (x - x0_)] += float(v);
        lo_[y - y0_] = std::min(lo_[y - y0_], x - x0_);
        hi_[y - y0_] = std::max(hi_[y - y0_], x - x0_);
        return true;
    }
    int x0_ = 0, y0_ = 0, w_ = 0, h_ = 0, W_ = 0, H_ = 0;
    std::vector<float> data_;
    std::vector<int> lo_, hi_;  // per row: the columns written (tile coordinates)
};

// A raster job's accumulation: its triangles' pixels straight into the three planes of its
// layer through the job's colour weights (float: plane c gets v x w[c]); its splats, which
// meet by the hundred at the pixels of a small ghost, are kept and summed in a mono tile
// first (fold_splats), so that each pixel's sum does not lose the small splats one by one
// against a large value.
class LayerTarget {
public:
    LayerTarget(PlanarImage& layer, const double* c, long* outside)
        : layer_(&layer), c_(c), outside_(outside),
          w_{float(c[0]), float(c[1]), float(c[2])} {}
    int width() const { return layer_->width(); }
    int height() const { return layer_->height(); }
    // Rows y0..y1 opened for writing (see PlanarImage::open_rows): before a row is written.
    void open_rows(int y0, int y1) { layer_->open_rows(y0, y1); }
    float* row(int c, int y) { return layer_->row(c, y); }
    const float* weights() const { return w_; }
    // A bilinear splat of energy v at (fx, fy), as MonoTile::splat, once folded.
    void splat(double fx, double fy, double v) { splats_.push_back({fx, fy, v}); }
    // The splats (in order) into `tile` over their box, folded into the layer.
    void fold_splats(MonoTile& tile) {
        double lo_x = 1e300, hi_x = -1e300, lo_y = 1e300, hi_y = -1e300;
        for (const Splat& s : splats_)
            if (std::fabs(s.fx - 0.5) < 1e9 && std::fabs(s.fy - 0.5) < 1e9) {
                lo_x = std::min(lo_x, s.fx);
                hi_x = std::max(hi_x, s.fx);
                lo_y = std::min(lo_y, s.fy);
                hi_y = std::max(hi_y, s.fy);
            }
        if (tile.reset(lo_x, hi_x, lo_y, hi_y, width(), height())) {
            for (const Splat& s : splats_) tile.splat(s.fx, s.fy, s.v, outside_);
            tile.fold(*layer_, c_);
        } else {
            *outside_ += long(splats_.size());  // (every one off the image, or not finite)
        }
        splats_.clear();
    }

private:
    struct Splat {
        double fx, fy, v;
    };
    PlanarImage* layer_;
    const double* c_;
    long* outside_;
    float w_[3];
    std::vector<Splat> splats_;
};

}  // namespace flaregen_render
