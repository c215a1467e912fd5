#include "reporter.h"

#include "log.h"

namespace snell::worker {
namespace {

// A result waits at most this long for others to share its call. Short tasks
// (small tiles, few samples) then go several to a call, which is where the
// coordinator's cost per task is felt; a long task's result is late by this
// much, against seconds of rendering.
constexpr auto kMaxHold = std::chrono::milliseconds(200);
// ReportBatch's bounds (proto/queue.proto): results per call, and the bytes a
// call may carry before a result must wait for the next (one larger result goes alone).
constexpr size_t kMaxBatch = 16;
constexpr size_t kMaxBatchBytes = size_t(1) << 20;

}  // namespace

Reporter::Reporter(Client& client, Heartbeat& heartbeat, Stop& stop, double grace_s, size_t max_waiting)
    : client_(client), heartbeat_(heartbeat), stop_(stop), grace_s_(grace_s), max_waiting_(std::max<size_t>(max_waiting, 1)),
      thread_([this] { run(); }) {}

Reporter::~Reporter() {
  {
    std::lock_guard lock(mutex_);
    closing_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void Reporter::submit(std::shared_ptr<Held> lease, v1::TileResult result, bool more_coming) {
  const size_t bytes = result.ByteSizeLong();
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return waiting_.size() < max_waiting_; });
  waiting_.push_back({std::move(lease), std::move(result), more_coming, bytes, std::chrono::steady_clock::now()});
  changed_.notify_all();
}

void Reporter::flush() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return waiting_.empty(); });
}

void Reporter::run() {
  std::unique_lock lock(mutex_);
  for (;;) {
    changed_.wait(lock, [&] { return !waiting_.empty() || closing_; });
    if (waiting_.empty()) return;  // closing with nothing left to deliver
    changed_.wait_until(lock, waiting_.front().since + kMaxHold, [&] { return batch_ready(); });
    std::vector<const Waiting*> batch;  // they stay put: submit only appends
    for (size_t i = 0, n = next_batch(); i < n; ++i) batch.push_back(&waiting_[i]);
    lock.unlock();
    deliver(batch);
    lock.lock();
    waiting_.erase(waiting_.begin(), waiting_.begin() + std::ptrdiff_t(batch.size()));
    changed_.notify_all();
  }
}

size_t Reporter::next_batch() const {
  size_t n = 1, bytes = waiting_.front().bytes;
  while (n < waiting_.size() && n < kMaxBatch && bytes + waiting_[n].bytes <= kMaxBatchBytes) bytes += waiting_[n++].bytes;
  return n;
}

bool Reporter::batch_ready() const {
  // Nothing more is coming soon (the last result ends the worker's batch), or
  // the renderer waits for room, or a call is full, or the worker is stopping.
  return closing_ || stop_.requested() || !waiting_.back().more_coming || waiting_.size() >= max_waiting_ ||
         next_batch() < waiting_.size();
}

void Reporter::deliver(const std::vector<const Waiting*>& batch) {
  // Retried until delivered, or until every lease is known lost, or (once
  // stopping) for the grace period.
  const auto give_up = [&] {
    if (stop_.requested() && stop_.seconds_since() >= grace_s_) return true;
    for (const Waiting* w : batch)
      if (w->lease->ending() != Ending::Stopped) return false;
    return true;
  };
  std::vector<const v1::TileResult*> results;
  for (const Waiting* w : batch) results.push_back(&w->result);
  const auto reported = client_.report_many(results, give_up);
  ++calls_;
  for (size_t i = 0; i < batch.size(); ++i) {
    log_delivery(*batch[i]->lease, reported[i]);
    heartbeat_.drop(*batch[i]->lease);
  }
}

void Reporter::log_delivery(const Held& lease, const Client::Reported& r) {
  switch (r.delivery) {
    case Delivery::Accepted:
      ++accepted_;
      if (r.tries > 1) log("result of ", lease.lease_id(), " delivered after ", r.tries, " tries");
      break;
    case Delivery::Stale:
      if (r.tries > 1 && r.reason.rfind("done", 0) == 0) {  // an earlier try got through (its answer did not), or another attempt
        log("result of ", lease.lease_id(), " found its task committed after ", r.tries, " tries");
      } else {
        log("result of ", lease.lease_id(), " dropped by the coordinator: ", r.reason);
      }
      break;
    case Delivery::Dropped:
      log("result of ", lease.lease_id(), " refused, the lease is not this worker's: ", r.reason);
      break;
    case Delivery::Refused:
      log("result of ", lease.lease_id(), " refused, not retried: ", r.reason);
      break;
    case Delivery::GaveUp:
      log("result of ", lease.lease_id(), " not delivered: ",
          lease.ending() == Ending::Stopped ? lease.detail() : "shutting down (" + r.reason + ")");
      break;
  }
}

}  // namespace snell::worker
