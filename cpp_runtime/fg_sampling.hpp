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

// Roberts' R2 sequence: x_i = frac(shift + i (1/g, 1/g^2)), g the plastic number; with a
// random shift per cell it stratifies the cell's samples (Cranley-Patterson rotation).
struct R2 {
    static constexpr double a1 = 0.75487766624669276005;  // 1 / 1.32471795724474602596
    static constexpr double a2 = 0.56984029099805326591;  // 1 / 1.32471795724474602596^2
    double u, v;
    R2(double shift_u, double shift_v) : u(shift_u), v(shift_v) {}
    void next() {
        u += a1;
        v += a2;
        u -= std::floor(u);
        v -= std::floor(v);
    }
};

}  // namespace flaregen_render
