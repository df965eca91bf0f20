#include "anatomesh/core/error.hpp"
#include "anatomesh/core/fs.hpp"
#include "anatomesh/core/parallel.hpp"
#include "anatomesh/core/progress.hpp"
#include "anatomesh/image/image.hpp"

#include "support/paths.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <numeric>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

using namespace anatomesh;
namespace fs = std::filesystem;

TEST(Geometry, IndexWorldRoundTripObliqueLeftHanded) {
  ImageGeometry g;
  g.size = {10, 20, 30, 1};
  g.spacing = {0.5, 1.25, 3.0};
  g.origin = {-10, 5, 2};
  const double a = 0.3;
  Mat3d R;
  R << std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a), 0, 0, 0, -1; // det = -1
  g.direction = R;
  ASSERT_TRUE(g.valid());
  EXPECT_NEAR(g.handedness(), -1.0, 1e-12);
  const Vec3d ijk(1.5, 7.25, 20);
  const Vec3d w = g.index_to_world(ijk);
  EXPECT_LT((g.world_to_index(w) - ijk).norm(), 1e-12);
  // Index axis 0 moves along direction column 0 by spacing[0].
  EXPECT_LT(((g.index_to_world({1, 0, 0}) - g.origin) - R.col(0) * 0.5).norm(), 1e-12);
}

TEST(Geometry, InvalidRejected) {
  ImageGeometry g;
  g.spacing = {1, 0, 1};
  EXPECT_FALSE(g.valid());
  EXPECT_THROW(Image<float>{g}, ParameterError);
}

TEST(Image, CastRoundsAndClamps) {
  ImageGeometry g;
  g.size = {4, 1, 1, 1};
  Image<float> f(g);
  f[0] = -3.6f;
  f[1] = 300.f;
  f[2] = std::nanf("");
  f[3] = 2.5f;
  auto u = cast_image<std::uint8_t>(f);
  EXPECT_EQ(u[0], 0);
  EXPECT_EQ(u[1], 255);
  EXPECT_EQ(u[2], 0);
  EXPECT_EQ(u[3], 2); // round half to even
  auto s = image_stats(AnyImage{f});
  EXPECT_EQ(s.nan, 1);
  EXPECT_EQ(s.finite, 3);
  EXPECT_DOUBLE_EQ(s.max, 300.0);
}

namespace {
/// sin(i)·1e-3 for i < 100000, summed in chunks of 1000 by parallel_reduce.
double chunked_sine_sum(ParallelAffinity* affinity = nullptr) {
  std::vector<double> v(100000);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::sin(static_cast<double>(i)) * 1e-3;
  return parallel_reduce<double>(
      0, static_cast<std::int64_t>(v.size()), 1000, 0.0,
      [&](std::int64_t b, std::int64_t e) {
        double s = 0;
        for (auto i = b; i < e; ++i)
          s += v[static_cast<std::size_t>(i)];
        return s;
      },
      [](double a, double b) { return a + b; }, affinity);
}
} // namespace

TEST(Parallel, DeterministicReductionAnyThreadCount) {
  auto sum_with = [&](int threads) {
    set_threads(threads);
    return chunked_sine_sum();
  };
  const double s1 = sum_with(1), s2 = sum_with(2), s4 = sum_with(4);
  EXPECT_EQ(s1, s2);
  EXPECT_EQ(s1, s4);
  set_threads(0);
}

// With a ParallelAffinity the body still sees exactly the fixed chunks, each once, on every
// loop that reuses it (also when the chunk count changes between loops), and a reduction gives
// the same bits as without it.
TEST(Parallel, AffinityKeepsTheFixedChunks) {
  ParallelAffinity affinity;
  for (const int threads : {1, 2, 4}) {
    set_threads(threads);
    for (const std::int64_t n :
         {std::int64_t{1000}, std::int64_t{1000}, std::int64_t{77}, std::int64_t{5000}}) {
      std::vector<std::atomic<int>> seen(static_cast<std::size_t>(n));
      std::atomic<int> bad{0};
      parallel_for(
          0, n, 128,
          [&](std::int64_t b, std::int64_t e) {
            if (b % 128 != 0 || e != std::min(b + 128, n)) ++bad;
            for (auto i = b; i < e; ++i)
              ++seen[static_cast<std::size_t>(i)];
          },
          &affinity);
      EXPECT_EQ(bad.load(), 0) << threads << " threads, n " << n;
      for (std::int64_t i = 0; i < n; ++i)
        ASSERT_EQ(seen[static_cast<std::size_t>(i)].load(), 1) << "item " << i << ", n " << n;
    }
    const double plain = chunked_sine_sum();
    EXPECT_EQ(plain, chunked_sine_sum(&affinity));
    EXPECT_EQ(plain, chunked_sine_sum(&affinity));
  }
  set_threads(0);
}

// parallel_phases: every fixed chunk once per pass, and no chunk of a pass starts before every
// chunk of the previous pass has finished (the barrier), for any thread count, also with more
// threads than chunks and than cores.
TEST(Parallel, PhasesRunEveryChunkOncePerPassAfterThePreviousPass) {
  constexpr int kPhases = 3;
  for (const int threads : {1, 2, 3, 8}) {
    set_threads(threads);
    for (const std::int64_t n :
         {std::int64_t{1000}, std::int64_t{77}, std::int64_t{128}, std::int64_t{5000}}) {
      const std::int64_t chunks = (n + 127) / 128;
      std::vector<std::atomic<int>> seen(static_cast<std::size_t>(kPhases * n));
      std::array<std::atomic<std::int64_t>, kPhases> finished{};
      std::atomic<int> bad_bounds{0}, early{0};
      parallel_phases(0, n, 128, kPhases, [&](int phase, std::int64_t b, std::int64_t e) {
        if (b % 128 != 0 || e != std::min(b + 128, n)) ++bad_bounds;
        if (phase > 0 && finished[static_cast<std::size_t>(phase - 1)].load() != chunks) ++early;
        // long enough that a missing barrier would let the other thread start the next pass
        std::this_thread::sleep_for(std::chrono::microseconds(50));
        for (auto i = b; i < e; ++i)
          ++seen[static_cast<std::size_t>(phase * n + i)];
        ++finished[static_cast<std::size_t>(phase)];
      });
      EXPECT_EQ(bad_bounds.load(), 0) << threads << " threads, n " << n;
      EXPECT_EQ(early.load(), 0) << threads << " threads, n " << n;
      for (std::int64_t k = 0; k < kPhases * n; ++k)
        ASSERT_EQ(seen[static_cast<std::size_t>(k)].load(), 1)
            << "pass " << k / n << ", item " << k % n << ", " << threads << " threads";
    }
  }
  // nothing to do: no call at all
  int calls = 0;
  parallel_phases(5, 5, 128, 2, [&](int, std::int64_t, std::int64_t) { ++calls; });
  parallel_phases(0, 10, 128, 0, [&](int, std::int64_t, std::int64_t) { ++calls; });
  EXPECT_EQ(calls, 0);
  set_threads(0);
}

// A pass never waits for a share that no running thread has claimed: called inside a
// parallel_for whose threads are all busy, each call finishes on the thread that made it.
// An exception from the body reaches the caller (after the region has ended), and no pass
// waits forever for the chunk that threw.
TEST(Parallel, PhasesFinishWhenNestedAndPassOnExceptions) {
  set_threads(2);
  std::atomic<std::int64_t> items{0};
  parallel_for(0, 6, 1, [&](std::int64_t, std::int64_t) {
    parallel_phases(0, 1000, 64, 2, [&](int, std::int64_t b, std::int64_t e) { items += e - b; });
  });
  EXPECT_EQ(items.load(), 6 * 2 * 1000);
  for (const int threads : {1, 2}) {
    set_threads(threads);
    std::atomic<int> ran{0};
    EXPECT_THROW(parallel_phases(0, 1000, 100, 2,
                                 [&](int phase, std::int64_t b, std::int64_t) {
                                   ++ran;
                                   if (phase == 0 && b == 300) throw std::runtime_error("chunk 3");
                                 }),
                 std::runtime_error);
    EXPECT_LE(ran.load(), 10) << "no chunk of pass 1 runs after pass 0 failed";
  }
  set_threads(0);
}

TEST(Parallel, MoreThreadsThanCoresRunWithoutTbbWarnings) {
  // `--threads N` above the core count: TBB's default worker limit is the cores less one, and
  // a larger arena would print "TBB Warning: The number of workers is currently limited ..."
  const int n = std::max(2, static_cast<int>(std::thread::hardware_concurrency())) + 2;
  set_threads(n);
  EXPECT_EQ(thread_count(), n);
  testing::internal::CaptureStderr();
  std::atomic<int> items{0};
  parallel_for(0, 64, 1, [&](std::int64_t b, std::int64_t e) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    items += static_cast<int>(e - b);
  });
  const std::string err = testing::internal::GetCapturedStderr();
  set_threads(0);
  EXPECT_EQ(items.load(), 64);
  EXPECT_EQ(err.find("TBB Warning"), std::string::npos) << err;
}

TEST(Progress, CancelThrows) {
  Progress p;
  p.report(0.5);
  p.cancel();
  EXPECT_THROW(p.report(0.6), Cancelled);
}

TEST(Fs, AtomicOutputLeavesNothingOnFailure) {
  auto dir = test::scratch_dir("atomic");
  const fs::path out = dir / "x.txt";
  try {
    AtomicOutput o(out, false);
    std::ofstream(o.temp_path()) << "partial";
    throw std::runtime_error("boom");
  } catch (const std::runtime_error&) {
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_TRUE(fs::is_empty(dir));
  {
    AtomicOutput o(out, false);
    std::ofstream(o.temp_path()) << "abc";
    o.commit();
  }
  EXPECT_TRUE(fs::exists(out));
  EXPECT_THROW(AtomicOutput(out, false), IoError);
  EXPECT_NO_THROW(AtomicOutput(out, true));
  EXPECT_THROW(AtomicOutput(dir / "missing" / "y.txt", true), IoError);
  // SHA-256 of "abc" (FIPS 180-2 test vector).
  EXPECT_EQ(sha256_file(out), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
}

TEST(Errors, ContextKeepsType) {
  try {
    try {
      throw FormatError("truncated");
    } catch (...) {
      rethrow_with_context("while reading 'a.nii'");
    }
  } catch (const FormatError& e) {
    EXPECT_STREQ(e.what(), "while reading 'a.nii': truncated");
    return;
  }
  FAIL();
}

TEST(Errors, NumbersInMessagesAreShortAndExact) {
  EXPECT_EQ(error_number(1e6), "1e+06");
  EXPECT_EQ(error_number(1e9), "1e+09");
  EXPECT_EQ(error_number(0.25), "0.25");
  EXPECT_EQ(error_number(10), "10");
  EXPECT_EQ(error_number(-3.5), "-3.5");
  EXPECT_EQ(error_number(1e-9), "1e-09"); // std::to_string gave "0.000000"
  EXPECT_EQ(error_number(0.1), "0.1");    // the shortest form that reads back exactly
  EXPECT_EQ(error_number(std::nan("")), "nan");
  EXPECT_EQ(error_number(-INFINITY), "-inf");
}
