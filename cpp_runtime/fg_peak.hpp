// The benchmark's machine figures: the float32 FMA peak of one core and its clock, measured
// independently of each other. Plain C++ (intrinsics), no Python.
//
// The peak loop keeps enough independent accumulator chains to cover the FMA latency on both
// FMA pipes of the widest vectors the flags allow (latency 4-5 x 2 pipes: at least 10 in
// flight), and no more than the target's vector registers hold beside its two constants:
// 12 chains of ymm on AVX2 (16 registers), 24 of zmm on AVX-512 (32 registers). A loop with
// more chains than registers spills accumulators to the stack and measures the spills (16
// chains on AVX2 read 26-27 G FMA/s of a 47 G FMA/s core). The clock is a chain of dependent
// integer additions, one per cycle on every x86 core since 2011; the peak divided by the clock
// is the FMA lanes per cycle (2 pipes x 8 lanes = 16 on AVX2 cores with two 256-bit FMA pipes).
//
// Both loops live in the section fg_peak, so that a test can read their machine code in the
// built core (objdump -j fg_peak) and check that the timed loop touches no stack.
#pragma once

#include <vector>

#include "fg_eval.hpp"

#if defined(__AVX512F__) || (defined(__AVX2__) && defined(__FMA__))
#include <immintrin.h>
#endif

namespace flaregen_peak {

#if defined(__AVX512F__)
using vec = __m512;
constexpr int lanes = 16, chains = 24;
inline vec set1(float v) { return _mm512_set1_ps(v); }
inline vec fma(vec a, vec b, vec c) { return _mm512_fmadd_ps(a, b, c); }
inline float sum(vec v) { return _mm512_reduce_add_ps(v); }
#elif defined(__AVX2__) && defined(__FMA__)
using vec = __m256;
constexpr int lanes = 8, chains = 12;
inline vec set1(float v) { return _mm256_set1_ps(v); }
inline vec fma(vec a, vec b, vec c) { return _mm256_fmadd_ps(a, b, c); }
inline float sum(vec v) {
    alignas(32) float t[8];
    _mm256_store_ps(t, v);
    return t[0] + t[1] + t[2] + t[3] + t[4] + t[5] + t[6] + t[7];
}
#else
using vec = float;
constexpr int lanes = 1, chains = 12;
inline vec set1(float v) { return v; }
inline vec fma(vec a, vec b, vec c) { return a * b + c; }
inline float sum(vec v) { return v; }
#endif

// `iterations` rounds of one FMA on every chain; returns their sum (so nothing is dead).
__attribute__((noinline, section("fg_peak"))) static float fma_loop(long iterations, float seed) {
    const vec m = set1(0.999999f), a = set1(1e-7f * seed);
    vec c[chains];
#pragma GCC unroll 32
    for (int i = 0; i < chains; ++i) c[i] = set1(seed + float(i));
    for (long it = 0; it < iterations; ++it) {
#pragma GCC unroll 32
        for (int i = 0; i < chains; ++i) c[i] = fma(c[i], m, a);
    }
    float total = 0.0f;
#pragma GCC unroll 32
    for (int i = 0; i < chains; ++i) total += sum(c[i]);
    return total;
}

// `iterations` rounds of 10 dependent integer additions (10 cycles a round).
__attribute__((noinline, section("fg_peak"))) static long add_chain(long iterations) {
    long x = 0;
#if defined(__x86_64__)
    asm volatile(
        "1:\n\t"
        "add $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\t"
        "add $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\tadd $1, %0\n\t"
        "dec %1\n\tjnz 1b\n"
        : "+r"(x), "+r"(iterations));
#else
    for (long it = 0; it < iterations; ++it) asm volatile("" : "+r"(x));
#endif
    return x;
}

inline volatile float sink = 0.0f;  // keeps the timed loops' results observable

// G FMA/s (float32, per lane) of `repeats` runs of `iterations` rounds, after a warm-up.
inline std::vector<double> fma_rates(int repeats, long iterations) {
    using flaregen_render::now_ns;
    std::vector<double> rates;
    sink = fma_loop(iterations / 10 + 1, 1.0f);
    for (int r = 0; r < repeats; ++r) {
        const double t0 = now_ns();
        const float s = fma_loop(iterations, 1.0f);
        const double dt = now_ns() - t0;
        sink = s;
        rates.push_back(double(iterations) * chains * lanes / dt);
    }
    return rates;
}

// GHz of `repeats` runs of the integer addition chain (10 additions per iteration).
inline std::vector<double> clock_rates(int repeats, long iterations) {
    using flaregen_render::now_ns;
    std::vector<double> rates;
    sink = float(add_chain(iterations / 10 + 1));
    for (int r = 0; r < repeats; ++r) {
        const double t0 = now_ns();
        const long x = add_chain(iterations);
        const double dt = now_ns() - t0;
        sink = float(x);
        rates.push_back(double(iterations) * 10.0 / dt);
    }
    return rates;
}

}  // namespace flaregen_peak
