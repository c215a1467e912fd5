// Delivers results on a thread of its own, in the order they were rendered, so
// that the next render overlaps the previous report. A finished result is kept
// and its Report retried (across coordinator restarts and Redis outages) until
// it is delivered or its lease is known lost; the heartbeat keeps the lease
// alive meanwhile. Results are idempotent by attempt, so a retry of a report
// that did arrive is harmless.
#pragma once

#include <atomic>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>

#include "client.h"
#include "heartbeat.h"
#include "stop.h"

namespace snell::worker {

class Reporter {
 public:
  // At most max_waiting results wait for delivery at once: past that, the
  // renders wait too, so an outage costs memory for a batch, not a backlog.
  Reporter(Client& client, Heartbeat& heartbeat, Stop& stop, double grace_s, size_t max_waiting);
  // Delivers what is still waiting (within the grace period once stopping), then joins.
  ~Reporter();
  // Hand over a finished result of a held lease; waits while max_waiting are undelivered.
  void submit(std::shared_ptr<Held> lease, v1::TileResult result);
  // Wait until everything handed over has been delivered or given up.
  void flush();
  uint64_t accepted() const { return accepted_.load(); }

 private:
  struct Waiting {
    std::shared_ptr<Held> lease;
    v1::TileResult result;
  };
  void run();
  void deliver(const Waiting& w);

  Client& client_;
  Heartbeat& heartbeat_;
  Stop& stop_;
  const double grace_s_;
  const size_t max_waiting_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<Waiting> waiting_;  // guarded by mutex_, including the one in flight (front)
  bool closing_ = false;         // guarded by mutex_
  std::atomic<uint64_t> accepted_{0};
  std::thread thread_;
};

}  // namespace snell::worker
