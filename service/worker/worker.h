// The worker loop, in named steps: lease -> renderer (scene, blobs, build,
// create: cached) -> render with a heartbeat -> report. A bad scene fails only
// its job (Fail RPC with the renderer's field path); nothing a task holds can
// crash the worker.
#pragma once

#include <atomic>
#include <optional>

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
  uint64_t tiles_done_ = 0;
};

}  // namespace snell::worker
