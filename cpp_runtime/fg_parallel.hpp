// Splitting independent work over threads. Plain C++.
#pragma once

#include <algorithm>
#include <cstddef>
#include <thread>
#include <vector>

namespace flaregen_render {

// fn(begin, end) over [0, count) in up to `threads` contiguous parts, one per thread (the
// calling thread takes the first), for parts that are independent: every element is then
// computed as without the split.
template <typename Fn>
inline void split_range(size_t count, int threads, Fn&& fn) {
    const size_t parts = std::max<size_t>(1, std::min<size_t>(size_t(std::max(threads, 1)), count));
    std::vector<std::thread> pool;
    for (size_t p = 1; p < parts; ++p)
        pool.emplace_back([&fn, count, parts, p] { fn(count * p / parts, count * (p + 1) / parts); });
    fn(0, count / parts);
    for (auto& t : pool) t.join();
}

}  // namespace flaregen_render
