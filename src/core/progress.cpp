#include "anatomesh/core/progress.hpp"

#include "anatomesh/core/error.hpp"

#include <algorithm>
#include <cmath>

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

} // namespace anatomesh
