// snell-worker --coordinator HOST:PORT [--threads N] [--id NAME] [--token-file PATH]
// Leases tile tasks from a Snell coordinator and renders them until SIGTERM.
#include <CLI/CLI.hpp>

#include <thread>

#include "client.h"
#include "log.h"
#include "stop.h"
#include "worker.h"

using namespace snell::worker;

int main(int argc, char** argv) {
  Stop stop;
  watch_signals(stop);  // first: every thread started later inherits the blocked signals

  CLI::App app{"snell-worker: renders tile tasks leased from a Snell coordinator over gRPC"};
  std::string coordinator, id, token_file;
  Options options;
  options.threads = int(std::thread::hardware_concurrency());
  app.add_option("--coordinator", coordinator, "coordinator gRPC address HOST:PORT")->required();
  app.add_option("--threads", options.threads, "render threads")->check(CLI::Range(1, 1024));
  app.add_option("--token-file", token_file,
                 "file whose first line is the worker token (default: $SNELL_WORKER_TOKEN)");
  app.add_option("--id", id, "worker id (default: host-pid-random, unique per process)");
  app.add_option("--lease-wait-ms", options.lease_wait_ms, "how long one Lease call blocks when nothing is queued");
  app.add_option("--grace-s", options.grace_s,
                 "on SIGTERM, finish a tile that ends within this many seconds, else hand it back");
  CLI11_PARSE(app, argc, argv);

  snell::v1::WorkerInfo me;
  me.set_host(host_name());
  me.set_worker_id(id.empty() ? make_worker_id(me.host()) : id);
  me.set_threads(uint32_t(options.threads));
  me.set_version("0.1.0");

  Client client(coordinator, me, stop, read_worker_token(token_file));
  stop.on_request([&client] { client.cancel_lease(); });
  return Worker(client, stop, options).run();
}
