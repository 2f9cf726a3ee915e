// parallel_for: split [0, n) into chunks handed out by an atomic counter to a few
// std::threads, the one way procedurals, render and sim spread work over CPUs.
// Plain threads rather than a task library, so the module does not tie itself to
// either of the two oneTBB builds that share the process (usd-core's and Debian's,
// pulled in by Embree).
//
// How many: available_cpus() (cpus.cpp), the CPUs this process may run on: the
// affinity mask, capped by the cgroup's CPU quota rounded up, never
// hardware_concurrency(), which counts the CPUs of the machine.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace celhair {

// min(CPUs in the affinity mask, ceil(cgroup quota / period)), at least 1; computed
// once per process. The cgroup files are read under $CELHAIR_CGROUP_ROOT when set
// (default /sys/fs/cgroup): cpu.max (v2) or cpu/cpu.cfs_quota_us and
// cpu/cpu.cfs_period_us (v1), in the process's own cgroup or any ancestor.
int available_cpus();

// The threads a call uses: `requested` when positive, else available_cpus().
inline int resolve_threads(int requested) { return requested > 0 ? requested : available_cpus(); }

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
