// The shutdown request: SIGTERM or SIGINT, received by a dedicated thread (the
// signals are blocked everywhere else), so waits can be woken safely.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <thread>

namespace snell::worker {

class Stop {
 public:
  using Clock = std::chrono::steady_clock;

  bool requested() const { return requested_.load(); }
  void request();
  // Sleep up to `d`; returns early (true) when stop is requested.
  bool wait_for(Clock::duration d);
  // Seconds since stop was requested (0 if it was not).
  double seconds_since() const;
  // When stop was requested (meaningful once requested()).
  Clock::time_point when() const;
  // Called once when stop is requested (e.g. to cancel a blocking RPC).
  void on_request(std::function<void()> callback);

 private:
  std::atomic<bool> requested_{false};
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  Clock::time_point when_{};
  std::function<void()> callback_;
};

// Block SIGTERM and SIGINT in this thread and every thread it starts later, and
// start the thread that turns them into stop.request(). Call first thing in main.
void watch_signals(Stop& stop);

}  // namespace snell::worker
