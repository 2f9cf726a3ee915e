// parallel_for: split [0, n) into chunks handed out by an atomic counter to a few
// std::threads. Plain threads rather than a task library, so the module does not
// tie itself to either of the two oneTBB builds that share the process (usd-core's
// and Debian's, pulled in by Embree).
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace celhair {

inline int resolve_threads(int requested) {
  if (requested > 0) return requested;
  unsigned hw = std::thread::hardware_concurrency();
  return hw == 0 ? 1 : static_cast<int>(hw);
}

// Calls fn(begin, end) on chunks of at most `grain` items; rethrows the first
// exception raised by any worker once all have stopped.
template <class Fn>
void parallel_for(size_t n, int threads, size_t grain, Fn&& fn) {
  if (n == 0) return;
  grain = std::max<size_t>(grain, 1);
  const int workers =
      std::max(1, std::min<int>(resolve_threads(threads), static_cast<int>((n + grain - 1) / grain)));
  if (workers == 1) {
    fn(size_t(0), n);
    return;
  }
  std::atomic<size_t> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&]() {
    try {
      for (;;) {
        size_t begin = next.fetch_add(grain);
        if (begin >= n) break;
        fn(begin, std::min(n, begin + grain));
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(error_mutex);
      if (!error) error = std::current_exception();
      next.store(n);
    }
  };
  std::vector<std::thread> pool;
  pool.reserve(workers - 1);
  for (int i = 1; i < workers; ++i) pool.emplace_back(work);
  work();
  for (auto& t : pool) t.join();
  if (error) std::rethrow_exception(error);
}

}  // namespace celhair
