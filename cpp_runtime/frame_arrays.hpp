// A frame's array work for the Python driver, natively and bit for bit with its numpy
// form (flaregen/render/stages/outputs.py, bursts.py): the layers' assembly (plus 0, gamut
// fix, image, ghosts' image) and the starburst's placement, on float32 (H, W, 3) arrays,
// rows shared among threads.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "fg_parallel.hpp"

namespace flaregen_render {

namespace py = pybind11;

// numpy's maximum: the first operand when it is larger or NaN, else the second. (Two
// selects, each on a comparison made anyway: with a short-circuit `||` GCC does not
// vectorise a loop of these, as a comparison may trap.)
inline float numpy_max(float a, float b) {
    const float larger = a > b ? a : b;
    return a != a ? a : larger;
}

// flaregen.render.spectrum.gamut_fix of `pixels` RGB pixels (at most kBlockPixels) in place:
// each channel at least `floor` times the pixel's largest channel (and that at least 0), with
// numpy's maximum, so bit for bit.
constexpr size_t kBlockPixels = 512;
inline void gamut_fix_block(float* __restrict px, size_t pixels, float floor) {
    float top[kBlockPixels];
    for (size_t i = 0; i < pixels; ++i)
        top[i] = numpy_max(numpy_max(numpy_max(px[3 * i], px[3 * i + 1]), px[3 * i + 2]),
                           0.0f) * floor;
    for (size_t i = 0; i < pixels; ++i)
        for (int c = 0; c < 3; ++c) px[3 * i + c] = numpy_max(px[3 * i + c], top[i]);
}

// The pixels of a C-contiguous float32 (H, W, 3) array (writeable unless `read_only`), else
// invalid_argument naming `what` (a py::array_t argument would convert another array to a
// copy and write into that instead).
inline float* rgb_pixels(const py::array& a, const char* what, bool read_only = false) {
    if (!a.dtype().is(py::dtype::of<float>()) || a.ndim() != 3 || a.shape(2) != 3 ||
        !(a.flags() & py::array::c_style) || !(read_only || a.writeable()))
        throw std::invalid_argument(std::string(what) + ": needs a writeable C-contiguous "
                                    "float32 (H, W, 3) array");
    return static_cast<float*>(const_cast<void*>(a.data()));
}

inline bool same_shape(const py::array& a, const py::array& b) {
    return a.shape(0) == b.shape(0) && a.shape(1) == b.shape(1);
}

// out = a + b, total += b, out = a - b and out = a + 0 (as sum() gives it: -0 becomes +0),
// elementwise.
inline void add(const float* __restrict a, const float* __restrict b, float* __restrict out,
                size_t n) {
    for (size_t j = 0; j < n; ++j) out[j] = a[j] + b[j];
}
inline void add_to(float* __restrict total, const float* __restrict b, size_t n) {
    for (size_t j = 0; j < n; ++j) total[j] = total[j] + b[j];
}
inline void subtract(const float* __restrict a, const float* __restrict b,
                     float* __restrict out, size_t n) {
    for (size_t j = 0; j < n; ++j) out[j] = a[j] - b[j];
}
inline void plus_zero(const float* __restrict a, float* __restrict out, size_t n) {
    for (size_t j = 0; j < n; ++j) out[j] = a[j] + 0.0f;
}

// The image and the ghosts' image of a render's layers (flaregen/render/stages/outputs.py,
// which gives the same in numpy) in one pass over blocks of pixels: each layer plus 0,
// gamut-fixed at `floor` unless it is negative, written back into the layers with
// `write_back`; `image` their sum in order (((l0 + l1) + l2) ...) and `ghost` (unless None)
// the image less l0. A block of every layer is read before the block of any output is
// written, so the outputs may be layers; `threads` share the blocks.
inline void combine_layers_py(py::list layers, float floor, py::array image, py::object ghost,
                              bool write_back, int threads) {
    float* sum = rgb_pixels(image, "combine_layers");
    std::vector<float*> in;
    std::vector<py::array> arrays{image};
    if (!ghost.is_none()) arrays.push_back(py::cast<py::array>(ghost));
    for (auto layer : layers) {
        arrays.push_back(py::cast<py::array>(layer));
        in.push_back(rgb_pixels(arrays.back(), "combine_layers"));
    }
    float* less = ghost.is_none() ? nullptr : rgb_pixels(arrays[1], "combine_layers");
    if (in.empty()) throw std::invalid_argument("combine_layers: no layers");
    for (const auto& a : arrays)
        if (!same_shape(a, image))
            throw std::invalid_argument("combine_layers: the layers and outputs differ in shape");
    const size_t pixels = size_t(image.shape(0)) * size_t(image.shape(1));
    py::gil_scoped_release release;
    const size_t blocks = (pixels + kBlockPixels - 1) / kBlockPixels;
    split_range(blocks, threads, [&](size_t first_block, size_t end_block) {
        float fixed[3 * kBlockPixels], first[3 * kBlockPixels], total[3 * kBlockPixels];
        for (size_t b = first_block; b < end_block; ++b) {
            const size_t start = b * kBlockPixels;
            const size_t count = std::min(kBlockPixels, pixels - start), m = 3 * count;
            for (size_t k = 0; k < in.size(); ++k) {
                float* layer = in[k] + 3 * start;
                float* values = k == 0 ? first : fixed;
                plus_zero(layer, values, m);
                if (floor >= 0.0f) gamut_fix_block(values, count, floor);
                if (write_back) std::copy(values, values + m, layer);
                if (k == 1) add(first, fixed, total, m);
                if (k > 1) add_to(total, fixed, m);
            }
            const float* image_block = in.size() == 1 ? first : total;
            if (less) subtract(image_block, first, less + 3 * start, m);
            std::copy(image_block, image_block + m, sum + 3 * start);
        }
    });
}

// In place, flaregen.render.starburst.place(image, burst * gain, x, y) for a float32 (H, W, 3)
// image, an (S, S, 3) float32 burst, a float32 gain and float64 x, y (a chief ray's pixel),
// bit for bit: the burst split bilinearly over four integer offsets, each added as
// float32(image + weight * float32(burst * gain)) with the weight and the sum in float64 (as
// numpy adds a float64 product to a float32 image). Each product is stored before it is
// added, so that it is not fused into the sum (the core is built with -ffp-contract=fast).
inline void place_burst_py(py::array image, py::array burst, float gain, double x, double y,
                           int threads) {
    float* dst = rgb_pixels(image, "place_burst");
    const float* src = rgb_pixels(burst, "place_burst", true);
    if (!std::isfinite(x) || !std::isfinite(y))
        throw std::invalid_argument("place_burst: the position must be finite");
    const long h = long(image.shape(0)), w = long(image.shape(1));
    const long sh = long(burst.shape(0)), sw = long(burst.shape(1));
    const double fx = std::floor(x), fy = std::floor(y), ax = x - fx, ay = y - fy;
    const long top0 = long(fy) - sh / 2, rows = std::max(0L, std::min(h, top0 + sh + 1) -
                                                             std::max(0L, top0));
    py::gil_scoped_release release;
    // threads take bands of the image's rows; each row takes the four offsets in order while
    // it is in cache (every pixel gets its four sums in the order of the numpy form)
    split_range(size_t(rows), threads, [&](size_t band_begin, size_t band_end) {
        const long band0 = std::max(0L, top0) + long(band_begin);
        const long band1 = std::max(0L, top0) + long(band_end);
        std::vector<double> row(size_t(3 * sw));
        for (long r = band0; r < band1; ++r) {
            for (int dy = 0; dy < 2; ++dy) {
                const long top = long(fy) + dy - sh / 2;
                if (r < top || r >= top + sh) continue;
                for (int dx = 0; dx < 2; ++dx) {
                    const double weight = (dx ? ax : 1.0 - ax) * (dy ? ay : 1.0 - ay);
                    if (weight == 0.0) continue;
                    const long left = long(fx) + dx - sw / 2;
                    const long c0 = std::max(0L, left), c1 = std::min(w, left + sw);
                    const long n = 3 * (c1 - c0);
                    const float* s = src + 3 * ((r - top) * sw + (c0 - left));
                    float* d = dst + 3 * (r * w + c0);
                    for (long j = 0; j < n; ++j) row[size_t(j)] = weight * double(s[j] * gain);
                    for (long j = 0; j < n; ++j) d[j] = float(double(d[j]) + row[size_t(j)]);
                }
            }
        }
    });
}

}  // namespace flaregen_render
