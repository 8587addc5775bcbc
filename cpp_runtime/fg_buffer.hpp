// Vectors whose growth leaves the new elements unset: for arrays that are written in full
// right after they grow (a zero fill would only be overwritten); and unset float arrays
// from malloc, for images whose owners write every part they later read. Plain C++.
#pragma once

#include <cstdlib>
#include <memory>
#include <new>
#include <type_traits>
#include <utility>
#include <vector>

namespace flaregen_render {

// std::allocator, but a value-initialisation (as resize makes) default-initialises: a
// number is left unset.
template <typename T>
struct UnsetAllocator : std::allocator<T> {
    template <typename U>
    struct rebind {
        using other = UnsetAllocator<U>;
    };
    UnsetAllocator() = default;
    template <typename U>
    UnsetAllocator(const UnsetAllocator<U>&) noexcept {}
    template <typename U>
    void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
    }
};

template <typename T>
using Buffer = std::vector<T, UnsetAllocator<T>>;

struct FreeDeleter {
    void operator()(float* p) const { std::free(p); }
};
using FloatArray = std::unique_ptr<float[], FreeDeleter>;

// n unset floats (freed with std::free once released).
inline FloatArray unset_floats(size_t n) {
    FloatArray p(static_cast<float*>(std::malloc((n > 0 ? n : 1) * sizeof(float))));
    if (!p) throw std::bad_alloc();
    return p;
}

}  // namespace flaregen_render
