// Keeps every lease the worker holds alive, with one heartbeat round for all
// of them, on a thread of its own: while a task's scene and blobs are fetched,
// its scene is built, its photons are traced and its tile renders, while it
// waits its turn in a batch, and until its result is delivered. Ends a lease
// (setting its cancel flag) when the coordinator says to stop (cancelled,
// failed, lease lost, done, job gone) or when shutdown has waited out its
// grace period.
//
// tick() is one step of the loop at a given time, so tests drive the timing
// and the decisions with a clock of their own and a HeartbeatCall of theirs.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "client.h"
#include "stop.h"

namespace snell::worker {

enum class Ending {
  None,
  Stopped,       // the coordinator said to stop: the lease is no longer this worker's to finish
  ShuttingDown,  // SIGTERM and the grace period is over: hand it back
};

// A lease the worker holds, from Lease until its result is delivered, it is
// handed back, or the coordinator says it is over. Thread-safe.
class Held {
 public:
  explicit Held(v1::TileTask task) : task_(std::move(task)) {}
  const v1::TileTask& task() const { return task_; }
  const std::string& lease_id() const { return task_.lease_id(); }
  // The flag the task's fetches, scene build, photon tracing and render watch.
  const std::atomic<bool>& cancel() const { return cancel_; }
  // The first ending wins; every ending sets the cancel flag.
  void end(Ending why, const std::string& detail);
  Ending ending() const { return ending_.load(); }
  std::string detail() const;

 private:
  const v1::TileTask task_;
  std::atomic<bool> cancel_{false};
  std::atomic<Ending> ending_{Ending::None};
  mutable std::mutex mutex_;
  std::string detail_;  // guarded by mutex_
};

// Sends one heartbeat for these tasks: a verdict per task, in order, or
// nullopt when the coordinator could not be reached.
using HeartbeatCall = std::function<std::optional<std::vector<LeaseVerdict>>(const std::vector<v1::TileTask>&)>;

class Heartbeat {
 public:
  using Clock = std::chrono::steady_clock;
  // Beats no faster than this, whatever a task asks.
  static constexpr std::chrono::milliseconds kMinInterval{50};

  Heartbeat(HeartbeatCall call, Stop& stop, double grace_s);
  ~Heartbeat();  // joins the thread, if started

  // Beat on a thread of its own until destroyed.
  void start();
  void hold(std::shared_ptr<Held> lease);
  // No more beats for it (delivered, handed back, failed or ended).
  void drop(const Held& lease);
  size_t held() const;

  // One step at `now`. After shutdown's grace period, ends every lease held.
  // When a beat is due (every heartbeat_ms of the tasks held, the first one
  // heartbeat_ms after leases are first held), sends one for all of them and
  // ends those the coordinator says to stop; an unanswered beat changes
  // nothing (the next one comes soon). Returns when the next beat is due.
  Clock::time_point tick(Clock::time_point now);

 private:
  void loop();
  Clock::duration interval() const;  // mutex_ held

  HeartbeatCall call_;
  Stop& stop_;
  const double grace_s_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::vector<std::shared_ptr<Held>> leases_;  // guarded by mutex_
  std::optional<Clock::time_point> next_beat_;  // guarded by mutex_; unset while nothing is held
  bool done_ = false;                          // guarded by mutex_
  std::thread thread_;
};

}  // namespace snell::worker
