// BlockCache: large buffers kept for reuse once freed, and an allocator drawing on it.
//
// The editor rebuilds a field on every drag step and renders a frame per change. The
// largest arrays (a cooked full head's packed cell boxes, ~40 MB; a 960x540 frame's nine
// buffers, ~60 MB) are freed back to the system by glibc (past its mmap threshold, or
// trimmed off the top of the heap), so each build or frame got fresh pages that the
// kernel faulted in and zeroed: 10-20k page faults, most of the incremental cell
// grid's time and ~40 ms of a refined frame. A freed block waits here for the next
// allocation of about its size instead (a new field is built while the old one still
// holds its blocks, and a frame is shown while the next renders, so several are kept).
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
  // From glibc's default mmap threshold on (128 KiB): such a block may be mapped for
  // itself and unmapped when freed, or trimmed off the top of the heap, depending on the
  // process's history (glibc raises the threshold as blocks are freed). At 1 MB a
  // 240x135 frame of the side tail still faulted in 1,206 fresh pages a frame (its
  // buffers are 130-520 KB each), 3 with its blocks kept here.
  static constexpr size_t kMinBytes = size_t(1) << 17;
  // Freed bytes kept at most (512 MB): a 1080p frame's buffers with their Cryptomatte
  // coverage and finishing passes come to ~290 MB, so the next frame of a sequence
  // reuses them (at 256 MB some were returned and faulted in again: 3 % of a frame).
  static constexpr size_t kKeptBytes = size_t(1) << 29;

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
      s.kept_bytes -= block.second;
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
    s.kept_bytes += it->second;
    s.sizes.erase(it);
    while (s.kept_bytes > kKeptBytes) {  // the oldest go first
      std::free(s.kept.front().first);
      s.kept_bytes -= s.kept.front().second;
      s.kept.pop_front();
    }
  }

 private:
  struct State {
    std::mutex mutex;
    std::deque<std::pair<void*, size_t>> kept;  // oldest first
    std::unordered_map<void*, size_t> sizes;    // blocks out, by address
    size_t kept_bytes = 0;
    ~State() {
      for (auto& block : kept) std::free(block.first);
    }
  };
  static State& state() {
    static State s;
    return s;
  }
};

// A std::vector allocator taking blocks of BlockCache::kMinBytes and more from the
// BlockCache. `Uninitialised`: new elements are left as they are (for a buffer written
// in full right after it grows), else value-initialised (zeroed) as std::allocator's.
template <class T, bool Uninitialised = true>
struct CachedBlockAllocator : std::allocator<T> {
  template <class U>
  struct rebind {
    using other = CachedBlockAllocator<U, Uninitialised>;
  };
  CachedBlockAllocator() = default;
  template <class U>
  CachedBlockAllocator(const CachedBlockAllocator<U, Uninitialised>&) noexcept {}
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
    if constexpr (Uninitialised)
      ::new (static_cast<void*>(p)) U;
    else
      ::new (static_cast<void*>(p)) U();
  }
  template <class U, class... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
};

// A zero-filled buffer drawing large blocks from the BlockCache.
template <class T>
using CachedVector = std::vector<T, CachedBlockAllocator<T, false>>;
// The same with its elements left as they are: for a buffer its writer fills in full
// (on its own threads: a frame's tiles), where zeroing it first would be a serial pass.
template <class T>
using CachedBuffer = std::vector<T, CachedBlockAllocator<T, true>>;

}  // namespace celhair
