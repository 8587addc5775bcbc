// Random numbers and low-discrepancy points for the renderer (header-only, no state).
#pragma once

#include <cmath>
#include <cstdint>

namespace flaregen_render {

// SplitMix64 finaliser: a good 64-bit mix, used as a counter-based generator.
inline uint64_t splitmix64(uint64_t x) {
    x += 0x9E3779B97F4A7C15ull;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
    return x ^ (x >> 31);
}

// A uniform double in [0, 1) determined by (a, b, c, d): the same arguments, the same number.
inline double hash_u01(uint64_t a, uint64_t b, uint64_t c, uint64_t d = 0) {
    uint64_t h = splitmix64(splitmix64(splitmix64(splitmix64(a) ^ b) ^ c) ^ d);
    return double(h >> 11) * (1.0 / 9007199254740992.0);
}

// The key of a random stream from up to three counters, each mixed in separately.
inline uint64_t stream_key(uint64_t a, uint64_t b, uint64_t c) {
    return splitmix64(splitmix64(splitmix64(a) ^ b) ^ c);
}

// Roberts' generalised golden-ratio (Kronecker) sequence in four dimensions:
// x_i = frac(shift + i * alpha), alpha_k = 1 / phi^k with phi the root of x^5 = x + 1. With a
// random shift per cell and emitter it stratifies the samples' positions in the cell (two
// dimensions) and their directions over the emitter's footprint (two more).
struct Kronecker4 {
    static constexpr double alpha[4] = {0.8566748838545029, 0.733891856627126,
                                        0.6287067210378086, 0.53859725722361};
    double shift[4];
    void at(long i, double* out) const {
        for (int k = 0; k < 4; ++k) {
            const double v = shift[k] + double(i) * alpha[k];
            out[k] = v - std::floor(v);
        }
    }
};

inline Kronecker4 kronecker4(uint64_t seed, uint64_t stream) {
    Kronecker4 k;
    for (int d = 0; d < 4; ++d) k.shift[d] = hash_u01(seed, stream, uint64_t(10 + d));
    return k;
}

}  // namespace flaregen_render
