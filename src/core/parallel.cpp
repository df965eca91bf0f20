#include "anatomesh/core/parallel.hpp"

#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/global_control.h>
#include <oneapi/tbb/info.h>
#include <oneapi/tbb/parallel_for.h>
#include <oneapi/tbb/partitioner.h>
#include <oneapi/tbb/task_arena.h>

#include <atomic>
#include <exception>
#include <memory>
#include <mutex>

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

} // namespace anatomesh
