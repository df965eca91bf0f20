#pragma once
/// \file
/// Progress reporting with cancellation. The library never prints: long algorithms take a
/// `Progress&`, call `report(fraction)` now and then and `check()` to honour cancellation.
/// The CLI subclasses it to draw a bar on stderr (terminal) or plain lines (pipes, logs).

#include <atomic>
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

} // namespace anatomesh
