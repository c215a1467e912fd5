#include "stop.h"

#include <csignal>

#include "log.h"

namespace snell::worker {

void Stop::request() {
  std::function<void()> callback;
  {
    std::lock_guard lock(mutex_);
    if (requested_) return;
    when_ = Clock::now();
    requested_ = true;
    callback = callback_;
  }
  cv_.notify_all();
  if (callback) callback();
}

bool Stop::wait_for(Clock::duration d) {
  std::unique_lock lock(mutex_);
  return cv_.wait_for(lock, d, [&] { return requested_.load(); });
}

double Stop::seconds_since() const {
  std::lock_guard lock(mutex_);
  return requested_ ? std::chrono::duration<double>(Clock::now() - when_).count() : 0.0;
}

Stop::Clock::time_point Stop::when() const {
  std::lock_guard lock(mutex_);
  return when_;
}

void Stop::on_request(std::function<void()> callback) {
  std::lock_guard lock(mutex_);
  callback_ = std::move(callback);
}

void watch_signals(Stop& stop) {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  std::thread watcher([&stop, set] {
    int sig = 0;
    sigwait(&set, &sig);
    log("received ", sig == SIGTERM ? "SIGTERM" : "SIGINT", ": finishing the current tile, then exiting");
    stop.request();
  });
  watcher.detach();  // blocked in sigwait for good when no signal comes; ends with the process
}

}  // namespace snell::worker
