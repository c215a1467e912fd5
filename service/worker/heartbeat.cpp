#include "heartbeat.h"

#include <algorithm>

#include "log.h"

namespace snell::worker {

using namespace std::chrono_literals;

void Held::end(Ending why, const std::string& detail) {
  Ending none = Ending::None;
  {
    std::lock_guard lock(mutex_);
    if (!ending_.compare_exchange_strong(none, why)) return;
    detail_ = detail;
  }
  cancel_ = true;
}

std::string Held::detail() const {
  std::lock_guard lock(mutex_);
  return detail_;
}

Heartbeat::Heartbeat(HeartbeatCall call, Stop& stop, double grace_s)
    : call_(std::move(call)), stop_(stop), grace_s_(grace_s) {}

Heartbeat::~Heartbeat() {
  {
    std::lock_guard lock(mutex_);
    done_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void Heartbeat::start() { thread_ = std::thread([this] { loop(); }); }

void Heartbeat::hold(std::shared_ptr<Held> lease) {
  std::lock_guard lock(mutex_);
  leases_.push_back(std::move(lease));
}

void Heartbeat::drop(const Held& lease) {
  std::lock_guard lock(mutex_);
  std::erase_if(leases_, [&](const auto& l) { return l.get() == &lease; });
  if (leases_.empty()) next_beat_.reset();
}

size_t Heartbeat::held() const {
  std::lock_guard lock(mutex_);
  return leases_.size();
}

Heartbeat::Clock::duration Heartbeat::interval() const {
  uint32_t ms = UINT32_MAX;
  for (const auto& l : leases_) ms = std::min(ms, l->task().heartbeat_ms());
  return std::max<Clock::duration>(std::chrono::milliseconds(ms), kMinInterval);
}

Heartbeat::Clock::time_point Heartbeat::tick(Clock::time_point now) {
  std::vector<std::shared_ptr<Held>> beat;
  {
    std::lock_guard lock(mutex_);
    if (stop_.requested() && now - stop_.when() >= std::chrono::duration<double>(grace_s_)) {
      for (const auto& l : leases_) l->end(Ending::ShuttingDown, "shutdown grace period over");
      leases_.clear();
      next_beat_.reset();
      return now + kMinInterval;
    }
    if (leases_.empty()) return now + kMinInterval;
    if (!next_beat_) next_beat_ = now + interval();
    if (now < *next_beat_) return *next_beat_;
    // Beats missed (a stalled call) are skipped: the next one is then an interval from now.
    *next_beat_ += interval();
    if (*next_beat_ <= now) next_beat_ = now + interval();
    beat = leases_;
  }
  std::vector<v1::TileTask> tasks;
  for (const auto& l : beat) tasks.push_back(l->task());
  const auto verdicts = call_(tasks);  // unreachable coordinator: keep working, try again next time
  std::lock_guard lock(mutex_);
  if (verdicts && verdicts->size() == beat.size()) {
    for (size_t i = 0; i < beat.size(); ++i) {
      if ((*verdicts)[i].keep_going) continue;
      beat[i]->end(Ending::Stopped, (*verdicts)[i].reason);
      std::erase(leases_, beat[i]);
    }
  }
  if (leases_.empty()) next_beat_.reset();
  return next_beat_ ? *next_beat_ : now + kMinInterval;
}

void Heartbeat::loop() {
  std::unique_lock lock(mutex_);
  while (!done_) {
    lock.unlock();
    const auto next = tick(Clock::now());
    lock.lock();
    // Wake often enough to honour the shutdown grace period promptly.
    wake_.wait_until(lock, std::min(next, Clock::now() + kMinInterval), [&] { return done_; });
  }
}

}  // namespace snell::worker
