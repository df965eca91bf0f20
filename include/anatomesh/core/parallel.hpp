#pragma once
/// \file
/// Deterministic data parallelism on oneTBB. The range [begin, end) is cut into fixed chunks of
/// `grain` items that do not depend on the thread count, and `parallel_reduce` combines the
/// per-chunk results in chunk order, so results are bit-identical for any `--threads`.
/// `set_threads(0)` or `set_threads(1)` makes everything serial.

#include <cstdint>
#include <functional>
#include <vector>

namespace anatomesh {

/// Sets the number of worker threads used by `parallel_for` (0 or 1 = serial; default: all cores).
void set_threads(int n);
/// The number of threads in use (1 when serial).
int thread_count();

/// Remembers which thread ran which chunks of a loop, so that the next loop over the same number
/// of chunks given the same object runs them on the same threads where it can (TBB's
/// affinity_partitioner; threads still steal chunks to balance). Loops that work on the same
/// items one after the other (an iterative solver's passes over the same vertices) then find
/// them in the cache of the core that last wrote them instead of moving them between cores.
/// Scheduling only: results never depend on it. Not thread-safe: one loop at a time.
class ParallelAffinity {
public:
  ParallelAffinity();
  ~ParallelAffinity();
  ParallelAffinity(const ParallelAffinity&) = delete;
  ParallelAffinity& operator=(const ParallelAffinity&) = delete;
  struct Impl;
  Impl& impl() { return *impl_; }

private:
  Impl* impl_;
};

/// Calls `body(chunk_begin, chunk_end)` for fixed chunks of at most `grain` items covering
/// [begin, end), possibly concurrently. `body` must be safe to run concurrently on disjoint chunks.
/// `affinity` (optional) schedules the chunks as the last loop given it did.
void parallel_for(std::int64_t begin, std::int64_t end, std::int64_t grain,
                  const std::function<void(std::int64_t, std::int64_t)>& body,
                  ParallelAffinity* affinity = nullptr);

/// Runs `phases` passes over the same fixed chunks of `grain` items in one parallel region:
/// `body(phase, chunk_begin, chunk_end)` for every chunk of pass 0, then (after a barrier: every
/// chunk of a pass is finished before any chunk of the next starts) pass 1, and so on. Each
/// thread owns a contiguous share of the chunks and runs it front to back in every pass, so
/// the items a thread wrote in one pass are the ones it reads in the next; a thread that has
/// finished its share takes chunks from the back of another's. One fork and one join for all
/// passes instead of one per pass. Same determinism as parallel_for: the chunks do not depend
/// on the thread count. `body` must be safe to run concurrently on disjoint chunks of a pass.
void parallel_phases(std::int64_t begin, std::int64_t end, std::int64_t grain, int phases,
                     const std::function<void(int, std::int64_t, std::int64_t)>& body);

/// Maps each fixed chunk to a value with `map(chunk_begin, chunk_end)` and returns the values in
/// chunk order, so that the caller can merge them deterministically.
template <class T, class Map>
std::vector<T> parallel_map_chunks(std::int64_t begin, std::int64_t end, std::int64_t grain,
                                   Map&& map, ParallelAffinity* affinity = nullptr) {
  if (grain < 1) grain = 1;
  const std::int64_t n = end > begin ? end - begin : 0;
  const std::int64_t chunks = (n + grain - 1) / grain;
  std::vector<T> out(static_cast<std::size_t>(chunks));
  parallel_for(
      0, chunks, 1,
      [&](std::int64_t c0, std::int64_t c1) {
        for (std::int64_t c = c0; c < c1; ++c) {
          const std::int64_t b = begin + c * grain;
          const std::int64_t e = b + grain < end ? b + grain : end;
          out[static_cast<std::size_t>(c)] = map(b, e);
        }
      },
      affinity);
  return out;
}

/// Deterministic reduction: per-chunk `map`, then `combine` left to right in chunk order.
template <class T, class Map, class Combine>
T parallel_reduce(std::int64_t begin, std::int64_t end, std::int64_t grain, T init, Map&& map,
                  Combine&& combine, ParallelAffinity* affinity = nullptr) {
  auto parts = parallel_map_chunks<T>(begin, end, grain, map, affinity);
  for (auto& p : parts) init = combine(init, p);
  return init;
}

} // namespace anatomesh
