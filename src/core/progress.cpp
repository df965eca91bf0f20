#include "anatomesh/core/progress.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

namespace anatomesh {

void Progress::report(double fraction, const char* stage) {
  check();
  if (!std::isfinite(fraction)) return;
  const int pct = static_cast<int>(std::clamp(fraction, 0.0, 1.0) * 100.0);
  if (stage != nullptr && stage_ != stage) {
    // A new stage restarts the percentage. Stage changes happen on the calling thread only.
    stage_ = stage;
    last_percent_.store(-1);
  }
  int last = last_percent_.load(std::memory_order_relaxed);
  while (pct > last) {
    if (last_percent_.compare_exchange_weak(last, pct)) {
      on_progress(pct / 100.0, stage_);
      break;
    }
  }
}

void Progress::check() const {
  if (cancelled()) throw Cancelled();
}

Progress& Progress::none() {
  static Progress p;
  return p;
}

ProgressThrottle::ProgressThrottle(double delay_s, double interval_s, Clock clock)
    : delay_(delay_s), interval_(interval_s), clock_(std::move(clock)) {
  if (!clock_)
    clock_ = [] {
      return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
          .count();
    };
}

bool ProgressThrottle::show(double fraction, const std::string& stage) {
  const double now = clock_();
  if (!started_ || stage != stage_) {
    stage_ = stage;
    started_ = true;
    shown_ = false;
    start_ = now;
  }
  if (fraction >= 1.0) { // complete a line that was started, else stay silent; the next report
    started_ = false;    // (even of a stage of the same name) starts a new stage
    return shown_;
  }
  if (now - start_ < delay_) return false;
  if (shown_ && now - last_ < interval_) return false;
  shown_ = true;
  last_ = now;
  return true;
}

} // namespace anatomesh
