#pragma once
// Shared plumbing of the benchmarks: thread count for us and ITK, medians, process CPU time, and
// the paired (interleaved) timing of ours against a peer.
#include "anatomesh/core/parallel.hpp"

#include <benchmark/benchmark.h>
#include <itkMultiThreaderBase.h>

#include <algorithm>
#include <chrono>
#include <ctime>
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

} // namespace anatomesh::bench
