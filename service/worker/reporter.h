// Delivers results on a thread of its own, in the order they were rendered, so
// that the next render overlaps the previous report. Results that are ready
// together travel in one ReportMany call: a call costs the coordinator about
// the same CPU whether it carries one small tile or several, so the results of
// a batched lease share one (see kMaxHold in reporter.cpp). A finished result is kept
// and its Report retried (across coordinator restarts and Redis outages) until
// it is delivered or its lease is known lost; the heartbeat keeps the lease
// alive meanwhile. Results are idempotent by attempt, so a retry of a report
// that did arrive is harmless.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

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
  // Hand over a finished result of a held lease; waits while max_waiting are
  // undelivered. more_coming: the worker is about to render another task it
  // holds, whose result may share this one's call.
  void submit(std::shared_ptr<Held> lease, v1::TileResult result, bool more_coming = false);
  // Wait until everything handed over has been delivered or given up.
  void flush();
  uint64_t accepted() const { return accepted_.load(); }
  uint64_t calls() const { return calls_.load(); }  // ReportMany calls made (each possibly retried)

 private:
  struct Waiting {
    std::shared_ptr<Held> lease;
    v1::TileResult result;
    bool more_coming = false;
    size_t bytes = 0;
    std::chrono::steady_clock::time_point since;
  };
  void run();
  // How many of the oldest waiting results go in the next call (mutex_ held).
  size_t next_batch() const;
  // Whether the next call should go now rather than wait for more (mutex_ held).
  bool batch_ready() const;
  void deliver(const std::vector<const Waiting*>& batch);
  void log_delivery(const Held& lease, const Client::Reported& reported);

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
  std::atomic<uint64_t> calls_{0};
  std::thread thread_;
};

}  // namespace snell::worker
