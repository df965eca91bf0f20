#pragma once
// Shared plumbing of the benchmarks: thread count for us and ITK, medians, process CPU time, and
// the paired (interleaved) timing of ours against a peer.
#include "anatomesh/core/parallel.hpp"

#include <benchmark/benchmark.h>
#include <itkMultiThreaderBase.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <ctime>
#include <thread>
#include <vector>

namespace anatomesh::bench {

/// Sets the thread count of ours (set_threads) and of ITK's global default alike.
inline void threads(int t) {
  set_threads(t);
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(static_cast<itk::ThreadIdType>(t));
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n == 0 ? 0 : n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

/// CPU seconds used by the whole process (all threads, kernel time included): on a machine shared
/// with other work, the one-thread figures in CPU seconds are steadier than wall seconds.
inline double process_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

/// Times `ours()` then `peer()` in every iteration; reports medians of the wall times and their
/// ratio, and medians of the process CPU times (on a loaded machine the CPU ratio of the
/// one-thread runs is the steadier measure of work).
template <class Ours, class Peer>
void paired(benchmark::State& s, Ours&& ours, Peer&& peer) {
  using clock = std::chrono::steady_clock;
  std::vector<double> to, tp, co, cp;
  for (auto _ : s) {
    const double c0 = process_cpu_s();
    const auto t0 = clock::now();
    ours();
    const auto t1 = clock::now();
    const double c1 = process_cpu_s();
    peer();
    const auto t2 = clock::now();
    const double c2 = process_cpu_s();
    to.push_back(std::chrono::duration<double>(t1 - t0).count());
    tp.push_back(std::chrono::duration<double>(t2 - t1).count());
    co.push_back(c1 - c0);
    cp.push_back(c2 - c1);
    s.SetIterationTime(to.back() + tp.back());
  }
  s.counters["ours_s"] = median(to);
  s.counters["itk_s"] = median(tp);
  s.counters["ratio"] = median(tp) / median(to);
  s.counters["ours_cpu_s"] = median(co);
  s.counters["itk_cpu_s"] = median(cp);
  s.counters["cpu_ratio"] = median(cp) / median(co);
}

/// What two single-threaded copies of one piece of work, run at once on two std::threads, say
/// about a 2-core machine. The copies share nothing but the input, the caches and the memory,
/// and never synchronise, so no 2-thread version of the same work can beat them:
/// `ceiling` = t1 (1/ta + 1/tb) is the speed-up of ideally balanced work, `fixed` = 2 t1 /
/// max(ta, tb) that of two fixed halves (t1: the work alone on one thread; ta, tb: the copies).
struct Copies {
  double ceiling = 0, fixed = 0;
  double slower_s = 0; ///< max(ta, tb)
};

/// Runs `run(start)` twice at once on one thread each (set_threads(1)). `run` makes what it
/// needs, calls `start()`, which returns once both copies are ready, and returns the seconds of
/// the work it timed after that; `t1_s` is that work's time alone.
template <class Run> Copies two_copies(double t1_s, Run&& run) {
  set_threads(1);
  std::atomic<int> ready{0};
  const auto start = [&] {
    ++ready;
    while (ready.load() < 2) {
    }
  };
  double ta = 0, tb = 0;
  std::thread first([&] { ta = run(start); });
  std::thread second([&] { tb = run(start); });
  first.join();
  second.join();
  return {t1_s * (1 / ta + 1 / tb), 2 * t1_s / std::max(ta, tb), std::max(ta, tb)};
}

} // namespace anatomesh::bench
