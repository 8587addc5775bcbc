// Accumulation: one job's energy goes into a double-precision mono buffer (a job has one
// wavelength), which is folded into the thread's RGB layer image through the wavelength's
// colour weights when the thread moves to another job. Double precision where millions of
// samples meet one pixel, one RGB update per pixel and job instead of one per sample, and
// every write bounds-checked: what falls outside the image is counted, never written.
// Plain C++.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace flaregen_render {

class MonoBuffer {
public:
    void reset(int width, int height) {
        w_ = width;
        h_ = height;
        data_.assign(size_t(w_) * h_, 0.0);
        clear_box();
    }
    int width() const { return w_; }
    int height() const { return h_; }

    // Add `v` at pixel (x, y); outside the image nothing is written (returns false).
    bool add(int x, int y, double v) {
        if (x < 0 || y < 0 || x >= w_ || y >= h_) return false;
        data_[size_t(y) * w_ + x] += v;
        grow(x, y);
        return true;
    }
    double* row(int y) { return data_.data() + size_t(y) * w_; }
    void mark_span(int x0, int x1, int y) {  // pixels x0..x1 of row y were written
        grow(x0, y);
        grow(x1, y);
    }

    // Bilinear splat of energy `v` at continuous pixel coordinates (fx, fy), pixel centres at
    // integer + 0.5; the parts of the footprint outside the image are dropped (counted).
    void splat(double fx, double fy, double v, long* outside) {
        const double gx = fx - 0.5, gy = fy - 0.5;
        if (!(std::fabs(gx) < 1e9 && std::fabs(gy) < 1e9)) {  // NaN or absurd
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

    bool empty() const { return x1_ < x0_; }

    // rgb += buffer * weights over the written box, then clear it.
    void fold_into(std::vector<float>& rgb, const double* weights) {
        if (empty()) return;
        for (int y = y0_; y <= y1_; ++y) {
            double* src = row(y);
            float* dst = rgb.data() + (size_t(y) * w_) * 3;
            for (int x = x0_; x <= x1_; ++x) {
                const double v = src[x];
                if (v == 0.0) continue;
                dst[3 * x] += float(v * weights[0]);
                dst[3 * x + 1] += float(v * weights[1]);
                dst[3 * x + 2] += float(v * weights[2]);
                src[x] = 0.0;
            }
        }
        clear_box();
    }

    double total() const {
        double s = 0.0;
        for (double v : data_) s += v;
        return s;
    }

private:
    void grow(int x, int y) {
        x0_ = std::min(x0_, x);
        x1_ = std::max(x1_, x);
        y0_ = std::min(y0_, y);
        y1_ = std::max(y1_, y);
    }
    void clear_box() {
        x0_ = y0_ = 1 << 30;
        x1_ = y1_ = -1;
    }
    int w_ = 0, h_ = 0;
    std::vector<double> data_;
    int x0_ = 0, x1_ = -1, y0_ = 0, y1_ = -1;
};

}  // namespace flaregen_render
