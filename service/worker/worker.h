// The worker loop, in named steps: lease a batch -> for each task in order:
// renderer (scene, blobs, build, create: cached) -> render -> report, with
// every held lease kept alive by one heartbeat throughout. A bad scene fails
// only its job (Fail RPC with the renderer's field path); nothing a task holds
// can crash the worker.
#pragma once

#include <memory>
#include <vector>

#include "caches.h"
#include "client.h"
#include "heartbeat.h"
#include "reporter.h"
#include "stop.h"

namespace snell::worker {

struct Options {
  int threads = 0;  // render threads (0: all cores)
  uint32_t lease_wait_ms = 2000;
  double grace_s = 2.0;    // on SIGTERM, finish a tile that ends within this, else hand it back
  // Tasks asked for per Lease (the coordinator caps it at its lease_batch_max and at
  // the job's fair share, so a job's last tiles still spread over the workers): the
  // coordinator's CPU per task is mostly per call, and 16 tasks a call halved it
  // against 4 at tile 16 (tests/bench part queue). A killed worker's batch is
  // reclaimed whole after the lease timeout.
  uint32_t max_tasks = 16;
  uint64_t memory_budget_bytes = 0;
  double max_build_s = 300;  // one scene build, import included, at most this long
};

class Worker {
 public:
  Worker(Client& client, Stop& stop, Options options);
  // Until stop is requested; returns the process exit code.
  int run();

 private:
  struct Rendered {
    TileBuffer buffer;
    v1::RenderStats stats;
  };
  // more_coming: another task of the same lease batch follows (its result may share the report).
  void process(const std::shared_ptr<Held>& lease, bool more_coming);
  void render_and_report(const std::shared_ptr<Held>& lease, bool more_coming);
  // The lease ended before a result: hand it back, or just let it go.
  void finish_ended(Held& lease);
  void fail(Held& lease, const std::string& field, const std::string& message, bool transient);
  Rendered render(const Held& lease, Renderer& renderer);
  v1::TileResult result_of(const v1::TileTask& task, const Rendered& rendered) const;

  Client& client_;
  Stop& stop_;
  Options options_;
  Caches caches_;
  Heartbeat heartbeat_;
  Reporter reporter_;
};

}  // namespace snell::worker
