// Helpers that generated kernel units include (after flaregen_kernel.h).
#ifndef FLAREGEN_KERNEL_IMPL_H
#define FLAREGEN_KERNEL_IMPL_H

// Hide a pointer's target from the optimiser, so that a kernel reads its coefficients from
// the packed array (one broadcast load each in vector code) instead of folding thousands of
// them into full-width vector constants (measured: that overflows L1 and halves the speed).
template <typename T>
static inline const T* fg_launder(const T* p) {
    asm("" : "+r"(p));
    return p;
}

// Integer power by repeated squaring with a run-time exponent: the seed's faster pow, kept
// out of line so that the `naive` baseline form really executes it per term.
template <typename T>
__attribute__((noinline)) T fg_ipow(T base, int exponent) {
    T result = T{} + 1.0f;  // one, for a scalar or a vector T
    while (exponent) {
        if (exponent & 1) result *= base;
        exponent >>= 1;
        base *= base;
    }
    return result;
}

// Integer power with a compile-time exponent, for the `monomial` form (lentil-style sums of
// coefficient times power products): unrolled by the templates into repeated squaring and
// always inlined, so that no call survives in a batch loop at any degree.
template <int E, typename T>
__attribute__((always_inline)) inline T fg_pow(T base) {
    static_assert(E >= 0, "fg_pow needs a non-negative exponent");
    if constexpr (E == 0) {
        return T(1);
    } else if constexpr (E == 1) {
        return base;
    } else if constexpr (E % 2 == 0) {
        const T half = fg_pow<E / 2>(base);
        return half * half;
    } else {
        return base * fg_pow<E - 1>(base);
    }
}

// The grid cell of one input of a piecewise unit: (v - lo) * scale clamped to 0..last and
// truncated (a floor, since it is >= 0). Branch-free: the clamps compile to min/max, and a
// loop of them vectorises (an int result).
template <typename T>
__attribute__((always_inline)) inline int fg_cell(T v, T lo, T scale, T last) {
    T c = (v - lo) * scale;
    c = c > T(0) ? c : T(0);
    c = c < last ? c : last;
    return static_cast<int>(c);
}

// Piecewise units evaluate blocks of rays in explicit vectors (GCC/Clang vector extensions)
// of the widest width the flags allow; without AVX two SSE registers' worth.
#if defined(__AVX512F__)
#define FG_VECTOR_BYTES 64
#elif defined(__AVX__)
#define FG_VECTOR_BYTES 32
#else
#define FG_VECTOR_BYTES 16
#endif

// Whether a unit's batch loop reads its coefficients as vectors broadcast once per call (an
// FMA takes each as a memory operand: one load, no other uop) rather than broadcasting each
// from its scalar in every block: on AMD Zen a broadcast from memory takes a floating-point
// pipe beside the FMAs' (a degree-5 ghost, 160 broadcasts beside 166 FMAs per block, measured
// 5.35 against 4.6 ns per ray). AVX-512 FMAs broadcast a scalar memory operand for free
// ({1to16}), so there the scalars stay (a sixteenth of the memory). -DFG_BROADCAST_ONCE=0 or 1
// chooses (the benchmark compares both).
#if !defined(FG_BROADCAST_ONCE) && defined(__AVX512F__)
#define FG_BROADCAST_ONCE 0
#elif !defined(FG_BROADCAST_ONCE)
#define FG_BROADCAST_ONCE 1
#endif

// ``p`` after a compiler barrier: what was stored through it is in memory, and the optimiser
// no longer knows what it points to (so it neither forwards the stored values nor folds them
// into constants), but loads through it may stay memory operands.
template <typename T>
__attribute__((always_inline)) inline const T* fg_published(T* p) {
    const T* q = p;
    asm("" : "+r"(q) : : "memory");
    return q;
}

// A vector of V from p (unaligned), and back.
template <typename V, typename T>
__attribute__((always_inline)) inline V fg_load(const T* p) {
    V v;
    __builtin_memcpy(&v, p, sizeof v);
    return v;
}
template <typename V, typename T>
__attribute__((always_inline)) inline void fg_store(T* p, V v) {
    __builtin_memcpy(p, &v, sizeof v);
}

// A value of type R from a scalar or an R (x - 0 is x exactly, so the compiler drops it).
template <typename R, typename S>
__attribute__((always_inline)) inline R fg_as(S x) {
    return x - R{};
}

// A pointer the optimiser must re-read at every use: per block of rays, so that a piece's
// coefficients are broadcast where the body uses them, not hoisted out of the loop over
// blocks into thousands of bytes of spilled vectors (measured: that doubles the cost of a
// block when pieces change every few blocks).
template <typename T>
__attribute__((always_inline)) inline const T* fg_opaque(const T* p) {
    asm volatile("" : "+r"(p));
    return p;
}

#endif  // FLAREGEN_KERNEL_IMPL_H
