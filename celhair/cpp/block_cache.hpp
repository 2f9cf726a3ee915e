// BlockCache: large buffers kept for reuse once freed, and an allocator drawing on it.
//
// The editor rebuilds a field on every drag step. Its largest array (the full head's
// packed cell boxes, ~40 MB) is past glibc's largest mmap threshold (32 MB), so each
// build got fresh pages that the kernel faulted in and zeroed: ~10k page faults, most
// of the incremental cell grid's time. A freed block waits here for the next build of
// about its size instead (the new field is built while the old one still holds its
// block, so two are kept).
#pragma once

#include <cstddef>
#include <cstdlib>
#include <deque>
#include <memory>
#include <mutex>
#include <new>
#include <unordered_map>
#include <utility>

namespace celhair {

class BlockCache {
 public:
  static constexpr size_t kMinBytes = size_t(1) << 24;  // 16 MB: glibc recycles smaller ones itself
  static constexpr size_t kKept = 2;                    // freed blocks kept at most

  // A block of at least `bytes`: a kept one of about that size, else a new one.
  static void* take(size_t bytes) {
    State& s = state();
    std::lock_guard<std::mutex> lock(s.mutex);
    auto best = s.kept.end();
    for (auto it = s.kept.begin(); it != s.kept.end(); ++it)
      if (it->second >= bytes && it->second <= bytes + bytes / 2 &&
          (best == s.kept.end() || it->second < best->second))
        best = it;
    std::pair<void*, size_t> block;
    if (best != s.kept.end()) {
      block = *best;
      s.kept.erase(best);
    } else {
      block = {std::malloc(bytes), bytes};
      if (!block.first) throw std::bad_alloc();
    }
    s.sizes[block.first] = block.second;
    return block.first;
  }

  // Give back a block from take(): kept for reuse (the oldest kept one freed if full).
  static void give(void* p) {
    State& s = state();
    std::lock_guard<std::mutex> lock(s.mutex);
    auto it = s.sizes.find(p);
    s.kept.emplace_back(p, it->second);
    s.sizes.erase(it);
    if (s.kept.size() > kKept) {
      std::free(s.kept.front().first);
      s.kept.pop_front();
    }
  }

 private:
  struct State {
    std::mutex mutex;
    std::deque<std::pair<void*, size_t>> kept;  // oldest first
    std::unordered_map<void*, size_t> sizes;    // blocks out, by address
    ~State() {
      for (auto& block : kept) std::free(block.first);
    }
  };
  static State& state() {
    static State s;
    return s;
  }
};

// A std::vector allocator that leaves new elements uninitialised (for a buffer written
// in full right after it grows) and takes blocks of BlockCache::kMinBytes and more
// from the BlockCache.
template <class T>
struct CachedBlockAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = CachedBlockAllocator<U>;
  };
  CachedBlockAllocator() = default;
  template <class U>
  CachedBlockAllocator(const CachedBlockAllocator<U>&) noexcept {}
  T* allocate(size_t n) {
    if (n * sizeof(T) >= BlockCache::kMinBytes) return static_cast<T*>(BlockCache::take(n * sizeof(T)));
    return std::allocator<T>::allocate(n);
  }
  void deallocate(T* p, size_t n) {
    if (n * sizeof(T) >= BlockCache::kMinBytes) return BlockCache::give(p);
    std::allocator<T>::deallocate(p, n);
  }
  template <class U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

}  // namespace celhair
