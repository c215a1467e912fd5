// Keeps a lease alive while its tile renders, on a thread of its own. Sets the
// render's cancel flag when the coordinator says to stop (lease reclaimed, job
// cancelled or failed) or when shutdown has waited out its grace period.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <string>
#include <thread>

#include "client.h"
#include "stop.h"

namespace snell::worker {

enum class CancelReason { None, LeaseLost, ShuttingDown };

class Heartbeat {
 public:
  Heartbeat(Client& client, const v1::TileTask& task, Stop& stop, double grace_s, std::atomic<bool>& cancel);
  ~Heartbeat();  // stops the thread
  CancelReason reason() const { return reason_.load(); }
  const std::string& detail() const { return detail_; }  // read after the destructor or when reason != None

 private:
  void loop();
  void cancel(CancelReason why, std::string detail);

  Client& client_;
  const v1::TileTask& task_;
  Stop& stop_;
  double grace_s_;
  std::atomic<bool>& cancel_;
  std::atomic<CancelReason> reason_{CancelReason::None};
  std::string detail_;
  std::mutex mutex_;
  std::condition_variable cv_;
  bool done_ = false;
  std::thread thread_;
};

}  // namespace snell::worker
