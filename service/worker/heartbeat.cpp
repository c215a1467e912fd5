#include "heartbeat.h"

#include <chrono>

namespace snell::worker {

using namespace std::chrono_literals;

Heartbeat::Heartbeat(Client& client, const v1::TileTask& task, Stop& stop, double grace_s, std::atomic<bool>& cancel)
    : client_(client), task_(task), stop_(stop), grace_s_(grace_s), cancel_(cancel), thread_([this] { loop(); }) {}

Heartbeat::~Heartbeat() {
  {
    std::lock_guard lock(mutex_);
    done_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

void Heartbeat::cancel(CancelReason why, std::string detail) {
  detail_ = std::move(detail);
  reason_ = why;
  cancel_ = true;
}

void Heartbeat::loop() {
  const auto interval = std::chrono::milliseconds(std::max<uint32_t>(task_.heartbeat_ms(), 50));
  auto next = std::chrono::steady_clock::now() + interval;
  std::unique_lock lock(mutex_);
  while (!done_) {
    // Wake often enough to honour the shutdown grace period promptly.
    cv_.wait_for(lock, 50ms, [&] { return done_; });
    if (done_) return;
    if (stop_.requested() && stop_.seconds_since() >= grace_s_) {
      return cancel(CancelReason::ShuttingDown, "shutdown grace period over");
    }
    if (std::chrono::steady_clock::now() < next) continue;
    next += interval;
    lock.unlock();
    const auto reply = client_.heartbeat(task_);  // unreachable coordinator: keep rendering, try again
    lock.lock();
    if (reply && !reply->keep_going()) return cancel(CancelReason::LeaseLost, reply->reason());
  }
}

}  // namespace snell::worker
