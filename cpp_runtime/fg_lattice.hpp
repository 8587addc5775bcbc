// The raster method's vertex index: lattice points (ix, iy) of a job's quadtree to vertex
// numbers. Plain C++.
//
// Open addressing with linear probing, at most half full, cleared in O(1) per job by a
// stamp and sized for the job: a table sized for the largest job made every lookup a cache
// miss, while a job's own table (a few thousand vertices) stays in the L2 cache. (Homes
// that keep lattice blocks together were measured worse: the quadtree's coarse levels put
// one vertex per block, and those vertices crowd the blocks' first slots.) Each slot holds
// key, value and stamp in 16 bytes.
#pragma once

#include <cstdint>
#include <vector>

namespace flaregen_render {
namespace detail {

class LatticeMap {
public:
    // Forget every entry; the table is sized for `expected` entries (at most half full) and
    // shrinks to that size, so that a small job's lookups stay in a small table.
    void clear(size_t expected) {
        size_t cap = 1024;
        while (cap < 2 * expected) cap <<= 1;
        if (slots_.size() != cap) {
            slots_.assign(cap, Slot{});
            stamp_ = 0;
        }
        if (++stamp_ == 0) {
            for (auto& s : slots_) s.stamp = 0;
            stamp_ = 1;
        }
        count_ = 0;
    }
    // The vertex of (ix, iy), or -1.
    int find(int ix, int iy) const {
        const uint64_t key = pack(ix, iy);
        const size_t mask = slots_.size() - 1;
        for (size_t i = home(ix, iy) & mask;; i = (i + 1) & mask) {
            const Slot& s = slots_[i];
            if (s.stamp != stamp_) return -1;
            if (s.key == key) return s.value;
        }
    }
    // The vertex of (ix, iy), inserting `next` if absent (then *added = true).
    int insert(int ix, int iy, int next, bool* added) {
        if (2 * (count_ + 1) > slots_.size()) grow();
        const uint64_t key = pack(ix, iy);
        const size_t mask = slots_.size() - 1;
        for (size_t i = home(ix, iy) & mask;; i = (i + 1) & mask) {
            Slot& s = slots_[i];
            if (s.stamp != stamp_) {
                s = {key, next, stamp_};
                ++count_;
                *added = true;
                return next;
            }
            if (s.key == key) {
                *added = false;
                return s.value;
            }
        }
    }

private:
    struct Slot {
        uint64_t key = 0;
        int value = 0;
        uint32_t stamp = 0;
    };
    static uint64_t pack(int ix, int iy) { return (uint64_t(uint32_t(ix)) << 32) | uint32_t(iy); }
    static size_t home(int ix, int iy) { return size_t(splitmix(pack(ix, iy))); }
    static uint64_t splitmix(uint64_t x) {
        x += 0x9E3779B97F4A7C15ull;
        x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
        x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
        return x ^ (x >> 31);
    }
    void grow() {
        std::vector<Slot> old;
        old.reserve(count_);
        for (const auto& s : slots_)
            if (s.stamp == stamp_) old.push_back(s);
        slots_.assign(slots_.size() * 2, Slot{});
        stamp_ = 1;
        count_ = 0;
        bool added = false;
        for (const auto& s : old) insert(int(s.key >> 32), int(uint32_t(s.key)), s.value, &added);
    }
    std::vector<Slot> slots_;
    uint32_t stamp_ = 0;
    size_t count_ = 0;
};

}  // namespace detail
}  // namespace flaregen_render
