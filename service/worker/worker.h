// The worker loop, in named steps: lease -> renderer (scene, blobs, build,
// create: cached) -> render with a heartbeat -> report. A bad scene fails only
// its job (Fail RPC with the renderer's field path); nothing a task holds can
// crash the worker.
#pragma once

#include <atomic>
#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>

#include "caches.h"
#include "client.h"
#include "heartbeat.h"
#include "stop.h"

namespace snell::worker {

struct Options {
  int threads = 0;            // render threads (0: all cores)
  uint32_t lease_wait_ms = 2000;
  double grace_s = 2.0;       // on SIGTERM, finish a tile that ends within this, else hand it back
};

// Delivers results on a thread of its own, so the next lease and render
// overlap the previous report: its queue round trips cost a few milliseconds
// per task, which is most of the service's overhead on small tiles.
class Reporter {
 public:
  Reporter(Client& client, double grace_s);
  // Delivers what is still waiting (within the grace period once stopping), then joins.
  ~Reporter();
  // Hand over a result; waits while the previous one is still undelivered, so
  // at most one task's result is ever in flight.
  void submit(v1::TileResult result);
  // Wait until everything handed over has been delivered or given up.
  void flush();
  uint64_t accepted() const { return accepted_.load(); }

 private:
  void run();
  Client& client_;
  double grace_s_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::optional<v1::TileResult> waiting_;  // guarded by mutex_
  bool busy_ = false;                      // a report is in flight; guarded by mutex_
  bool closing_ = false;                   // guarded by mutex_
  std::atomic<uint64_t> accepted_{0};
  std::thread thread_;
};

class Worker {
 public:
  Worker(Client& client, Stop& stop, Options options);
  // Until stop is requested; returns the process exit code.
  int run();

 private:
  void process(const v1::TileTask& task);
  struct Rendered {
    TileBuffer buffer;
    v1::RenderStats stats;
    CancelReason cancelled = CancelReason::None;
    std::string detail;
  };
  Rendered render(const v1::TileTask& task, Renderer& renderer);
  void report(const v1::TileTask& task, const Rendered& rendered);

  Client& client_;
  Stop& stop_;
  Options options_;
  Caches caches_;
  Reporter reporter_;
};

}  // namespace snell::worker
