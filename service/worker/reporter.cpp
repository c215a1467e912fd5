#include "reporter.h"

#include "log.h"

namespace snell::worker {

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

void Reporter::submit(std::shared_ptr<Held> lease, v1::TileResult result) {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return waiting_.size() < max_waiting_; });
  waiting_.push_back({std::move(lease), std::move(result)});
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
    const Waiting& front = waiting_.front();  // stays put: submit only appends
    lock.unlock();
    deliver(front);
    lock.lock();
    waiting_.pop_front();
    changed_.notify_all();
  }
}

void Reporter::deliver(const Waiting& w) {
  Held& lease = *w.lease;
  // Retried until delivered, or until the lease is known lost, or (once
  // stopping) for the grace period.
  const auto give_up = [&] {
    return lease.ending() == Ending::Stopped || (stop_.requested() && stop_.seconds_since() >= grace_s_);
  };
  const auto [delivery, reason, tries] = client_.report(w.result, give_up);
  switch (delivery) {
    case Delivery::Accepted:
      ++accepted_;
      if (tries > 1) log("result of ", lease.lease_id(), " delivered after ", tries, " tries");
      break;
    case Delivery::Stale:
      if (tries > 1 && reason.rfind("done", 0) == 0) {  // an earlier try got through (its answer did not), or another attempt
        log("result of ", lease.lease_id(), " found its task committed after ", tries, " tries");
      } else {
        log("result of ", lease.lease_id(), " dropped by the coordinator: ", reason);
      }
      break;
    case Delivery::Dropped:
      log("result of ", lease.lease_id(), " refused, the lease is not this worker's: ", reason);
      break;
    case Delivery::Refused:
      log("result of ", lease.lease_id(), " refused, not retried: ", reason);
      break;
    case Delivery::GaveUp:
      log("result of ", lease.lease_id(), " not delivered: ",
          lease.ending() == Ending::Stopped ? lease.detail() : "shutting down (" + reason + ")");
      break;
  }
  heartbeat_.drop(lease);
}

}  // namespace snell::worker
