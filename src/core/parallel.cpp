#include "anatomesh/core/parallel.hpp"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

namespace anatomesh {
namespace {
std::atomic<int> g_threads{0}; // 0 = not set: all cores
std::unique_ptr<tbb::task_arena> g_arena;
// raises TBB's worker limit (the cores less one) when more threads than cores are asked for;
// without it TBB ignores the request with a warning on stderr
std::unique_ptr<tbb::global_control> g_limit;
std::mutex g_mutex;

tbb::task_arena& arena() {
  std::lock_guard<std::mutex> lock(g_mutex);
  if (!g_arena) {
    const int n = g_threads.load() > 0 ? g_threads.load() : tbb::info::default_concurrency();
    g_arena = std::make_unique<tbb::task_arena>(n);
  }
  return *g_arena;
}
} // namespace

void set_threads(int n) {
  std::lock_guard<std::mutex> lock(g_mutex);
  g_threads.store(n <= 0 ? 1 : n);
  g_arena.reset();
  if (n > tbb::info::default_concurrency())
    g_limit = std::make_unique<tbb::global_control>(tbb::global_control::max_allowed_parallelism,
                                                    static_cast<std::size_t>(n));
  else
    g_limit.reset();
}

int thread_count() {
  const int n = g_threads.load();
  return n > 0 ? n : tbb::info::default_concurrency();
}

struct ParallelAffinity::Impl {
  tbb::affinity_partitioner partitioner;
};
ParallelAffinity::ParallelAffinity() : impl_(new Impl) {}
ParallelAffinity::~ParallelAffinity() {
  delete impl_;
}

void parallel_for(std::int64_t begin, std::int64_t end, std::int64_t grain,
                  const std::function<void(std::int64_t, std::int64_t)>& body,
                  ParallelAffinity* affinity) {
  if (end <= begin) return;
  if (grain < 1) grain = 1;
  const std::int64_t chunks = (end - begin + grain - 1) / grain;
  if (thread_count() <= 1 || chunks == 1) {
    for (std::int64_t c = 0; c < chunks; ++c) {
      const std::int64_t b = begin + c * grain;
      body(b, std::min(end, b + grain));
    }
    return;
  }
  // Chunks are fixed by `grain`, independent of the thread count; TBB only schedules them.
  const auto run = [&](const tbb::blocked_range<std::int64_t>& r) {
    for (std::int64_t c = r.begin(); c < r.end(); ++c) {
      const std::int64_t b = begin + c * grain;
      body(b, std::min(end, b + grain));
    }
  };
  arena().execute([&] {
    const tbb::blocked_range<std::int64_t> range(0, chunks, 1);
    if (affinity != nullptr)
      tbb::parallel_for(range, run, affinity->impl().partitioner);
    else
      tbb::parallel_for(range, run, tbb::simple_partitioner());
  });
}

namespace {
/// A thread's share of chunks [front, back), claimed from the front by its owner and from the
/// back by the others, both ends in one word so that a claim is one compare-and-swap.
struct alignas(64) Share {
  std::atomic<std::uint64_t> ends{0};
  static std::uint64_t pack(std::uint32_t front, std::uint32_t back) {
    return (static_cast<std::uint64_t>(front) << 32) | back;
  }
  void reset(std::uint32_t front, std::uint32_t back) {
    ends.store(pack(front, back), std::memory_order_relaxed);
  }
  /// Takes the first chunk (owner) or the last (thief); false when the share is empty.
  bool claim(bool from_front, std::uint32_t& chunk) {
    std::uint64_t e = ends.load(std::memory_order_relaxed);
    while (true) {
      const auto front = static_cast<std::uint32_t>(e >> 32), back = static_cast<std::uint32_t>(e);
      if (front >= back) return false;
      const std::uint64_t next = from_front ? pack(front + 1, back) : pack(front, back - 1);
      if (ends.compare_exchange_weak(e, next, std::memory_order_acq_rel,
                                     std::memory_order_relaxed)) {
        chunk = from_front ? front : back - 1;
        return true;
      }
    }
  }
};
struct alignas(64) Counter {
  std::atomic<std::int64_t> v{0};
};
} // namespace

void parallel_phases(std::int64_t begin, std::int64_t end, std::int64_t grain, int phases,
                     const std::function<void(int, std::int64_t, std::int64_t)>& body) {
  if (end <= begin || phases <= 0) return;
  if (grain < 1) grain = 1;
  const std::int64_t chunks = (end - begin + grain - 1) / grain;
  const int nt = thread_count();
  // serial, a single chunk, or more chunks than a share's 32-bit ends hold: one loop per pass
  if (nt <= 1 || chunks == 1 || chunks > std::int64_t{0xffffffff}) {
    for (int ph = 0; ph < phases; ++ph)
      parallel_for(begin, end, grain, [&](std::int64_t b, std::int64_t e) { body(ph, b, e); });
    return;
  }
  const auto run_chunk = [&](int phase, std::int64_t c) {
    const std::int64_t b = begin + c * grain;
    body(phase, b, std::min(end, b + grain));
  };
  const int P = static_cast<int>(std::min<std::int64_t>(nt, chunks));
  // per pass: the shares and (for the barriers, all passes but the last) the count of finished
  // chunks; separate, so no pass resets what a late thread of the previous one still reads
  std::vector<Share> shares(static_cast<std::size_t>(phases) * static_cast<std::size_t>(P));
  std::vector<Counter> done(static_cast<std::size_t>(phases - 1));
  for (int ph = 0; ph < phases; ++ph)
    for (int t = 0; t < P; ++t)
      shares[static_cast<std::size_t>(ph * P + t)].reset(
          static_cast<std::uint32_t>(chunks * t / P),
          static_cast<std::uint32_t>(chunks * (t + 1) / P));
  std::exception_ptr error;
  std::mutex error_mutex;
  std::atomic<bool> failed{false};
  const auto participant = [&](int t) {
    for (int ph = 0; ph < phases; ++ph) {
      std::int64_t did = 0;
      // own share from the front, then the others' from the back. A thread waits at the
      // barrier only for chunks that a running thread has claimed, so the pass ends even when
      // TBB runs fewer participants at once than there are shares (down to one).
      for (int s = 0; s < P; ++s) {
        Share& sh = shares[static_cast<std::size_t>(ph * P + (t + s) % P)];
        std::uint32_t c = 0;
        while (sh.claim(s == 0, c)) {
          if (!failed.load(std::memory_order_relaxed)) {
            try {
              run_chunk(ph, c);
            } catch (...) {
              std::lock_guard<std::mutex> lock(error_mutex);
              if (!error) error = std::current_exception();
              failed.store(true);
            }
          }
          ++did;
        }
      }
      // after the last pass no barrier: every chunk has been claimed, and the region's join
      // waits for the threads that run them
      if (ph + 1 == phases) break;
      Counter& d = done[static_cast<std::size_t>(ph)];
      d.v.fetch_add(did, std::memory_order_acq_rel);
      // spin (a pass's wait is microseconds), then yield: with more threads than cores the
      // thread being waited for may need this core
      for (int spins = 0; d.v.load(std::memory_order_acquire) < chunks;) {
        if (spins < 4096) {
          ++spins;
#if defined(__x86_64__) || defined(__i386__)
          __builtin_ia32_pause();
#endif
        } else {
          std::this_thread::yield();
        }
      }
    }
  };
  arena().execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<int>(0, P, 1),
        [&](const tbb::blocked_range<int>& r) {
          for (int t = r.begin(); t < r.end(); ++t)
            participant(t);
        },
        tbb::static_partitioner());
  });
  if (error) std::rethrow_exception(error);
}

} // namespace anatomesh
