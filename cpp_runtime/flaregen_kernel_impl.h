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
    T result = T(1);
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
// truncated (a floor, since it is >= 0). Branch-free: the clamps compile to min/max.
template <typename T>
__attribute__((always_inline)) inline long fg_cell(T v, T lo, T scale, T last) {
    T c = (v - lo) * scale;
    c = c > T(0) ? c : T(0);
    c = c < last ? c : last;
    return static_cast<long>(c);
}

#endif  // FLAREGEN_KERNEL_IMPL_H
