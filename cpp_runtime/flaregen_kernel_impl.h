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

#endif  // FLAREGEN_KERNEL_IMPL_H
