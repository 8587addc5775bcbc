// Accumulation into a thread's RGB layer images: a sample's (or a triangle's) energy at one
// wavelength, through that wavelength's colour weights. The splat method accumulates in
// double precision, where millions of samples meet one pixel, so energy does not drift with
// the sample count; the raster method, which adds a few triangles per pixel and job, in
// single precision, which halves its memory traffic. Every write is bounds-checked: what
// falls outside the image is counted, never written. (A per-job mono buffer folded into RGB
// was measured slower: a wide ghost's fold touches the whole frame once per job, more than
// its samples do.) Plain C++.
#pragma once

#include <cmath>
#include <vector>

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

}  // namespace flaregen_render
