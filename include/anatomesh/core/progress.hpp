#pragma once
/// \file
/// Progress reporting with cancellation. The library never prints: long algorithms take a
/// `Progress&`, call `report(fraction)` now and then and `check()` to honour cancellation.
/// The CLI subclasses it to draw a bar on stderr (terminal) or plain lines (pipes, logs).

#include <atomic>
#include <functional>
#include <string>

namespace anatomesh {

class Progress {
public:
  virtual ~Progress() = default;

  /// Reports that `fraction` ∈ [0, 1] of the stage `stage` is done. Thread-safe; cheap when
  /// nothing changed by at least 1%. Also checks for cancellation.
  void report(double fraction, const char* stage = nullptr);

  /// Throws `Cancelled` when `cancel()` was called.
  void check() const;

  /// Asks the running algorithm to stop at its next check (from any thread, or a signal handler).
  void cancel() noexcept { cancelled_.store(true, std::memory_order_relaxed); }
  bool cancelled() const noexcept { return cancelled_.load(std::memory_order_relaxed); }

  /// The no-op instance, for callers that do not care.
  static Progress& none();

protected:
  /// Called at most about 100 times per stage, with a monotone fraction.
  virtual void on_progress(double /*fraction*/, const std::string& /*stage*/) {}

private:
  std::atomic<bool> cancelled_{false};
  std::atomic<int> last_percent_{-1};
  std::string stage_;
};

/// When a progress display shows an update (the CLI's rate limit, kept here so that it can be
/// tested with an injected clock): nothing during the first `delay_s` seconds of a stage (work
/// shorter than that shows nothing at all), then at most one update every `interval_s` seconds,
/// and a stage's end (fraction 1) whenever something of that stage was shown, so that its line is
/// completed. A stage starts at its first report, and again after its end. Not thread-safe: call
/// it under the display's lock.
class ProgressThrottle {
public:
  /// Monotone seconds (default: std::chrono::steady_clock).
  using Clock = std::function<double()>;
  ProgressThrottle(double delay_s, double interval_s, Clock clock = {});
  /// Whether to show `fraction` of `stage` now.
  bool show(double fraction, const std::string& stage);
  /// Whether something of the current stage was shown.
  bool shown() const { return shown_; }

private:
  double delay_, interval_;
  Clock clock_;
  std::string stage_;
  bool started_ = false, shown_ = false;
  double start_ = 0, last_ = 0;
};

} // namespace anatomesh
