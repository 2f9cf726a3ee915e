// A cancel token for one render: the UI thread sets it, the tile loop checks it
// before each tile and stops handing out tiles. It also counts the tiles that
// finished, and how many had finished when the cancel came, so the render's
// statistics tell how many tiles ran after the cancel (at most the ones in
// flight, one per thread).
#pragma once

#include <atomic>
#include <cstdint>

namespace celhair::render {

struct CancelToken {
  std::atomic<bool> cancelled{false};
  std::atomic<uint64_t> tiles_done{0};
  std::atomic<uint64_t> tiles_done_at_cancel{0};

  // Flag first, count second: a tile finishing in between counts as after the cancel.
  void cancel() {
    if (!cancelled.exchange(true)) tiles_done_at_cancel.store(tiles_done.load());
  }
  bool is_cancelled() const { return cancelled.load(std::memory_order_relaxed); }
  uint64_t tiles_after_cancel() const {
    return is_cancelled() ? tiles_done.load() - tiles_done_at_cancel.load() : 0;
  }
};

}  // namespace celhair::render
