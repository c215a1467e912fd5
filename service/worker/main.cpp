// snell-worker --coordinator HOST:PORT[,HOST:PORT...] [--threads N] [--token-file PATH]
//              [--memory-budget BYTES] [--max-tasks N] [--tls-ca FILE [--tls-cert FILE --tls-key FILE]]
// Leases tile tasks from Snell coordinators and renders them until SIGTERM.
#include <CLI/CLI.hpp>

#include <thread>

#include "client.h"
#include "log.h"
#include "memory.h"
#include "stop.h"
#include "worker.h"

using namespace snell::worker;

namespace {

struct Flags {
  std::vector<std::string> coordinators;
  std::string id, token_file, tls_ca, tls_cert, tls_key, memory_budget;
};

ClientOptions client_options(const Flags& f, uint64_t budget) {
  ClientOptions o;
  o.coordinators = split_addresses(f.coordinators);
  o.token = read_worker_token(f.token_file);
  o.token_file = f.token_file;
  o.tls = !f.tls_ca.empty() || !f.tls_cert.empty();
  if (!f.tls_ca.empty()) o.tls_ca = read_file(f.tls_ca);
  if (!f.tls_cert.empty()) o.tls_cert = read_file(f.tls_cert);
  if (!f.tls_key.empty()) o.tls_key = read_file(f.tls_key);
  o.memory_budget_bytes = budget;
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  Stop stop;
  watch_signals(stop);  // first: every thread started later inherits the blocked signals

  CLI::App app{"snell-worker: renders tile tasks leased from Snell coordinators over gRPC"};
  Flags f;
  Options options;
  options.threads = int(std::thread::hardware_concurrency());
  app.add_option("--coordinator", f.coordinators,
                 "coordinator gRPC address HOST:PORT; several (A,B or repeated) are tried in order, "
                 "failing over when one is unreachable")
      ->required();
  app.add_option("--threads", options.threads, "render threads")->check(CLI::Range(1, 1024));
  app.add_option("--token-file", f.token_file,
                 "file whose first line is the worker token (default: $SNELL_WORKER_TOKEN)");
  app.add_option("--tls-ca", f.tls_ca, "PEM file of the CA that signed the coordinators' certificates (enables TLS)");
  auto* cert = app.add_option("--tls-cert", f.tls_cert, "PEM client certificate chain, for mTLS (with --tls-key)");
  auto* key = app.add_option("--tls-key", f.tls_key, "PEM private key of --tls-cert");
  cert->needs(key);
  key->needs(cert);
  app.add_option("--memory-budget", f.memory_budget,
                 "bytes the worker's caches (scenes, meshes, photon maps) may hold, e.g. 4G (default: half of the "
                 "machine's RAM, or of the container's memory limit when lower)");
  app.add_option("--max-build-s", options.max_build_s,
                 "a scene build (mesh import included) taking longer fails its task, which then costs a try")
      ->capture_default_str();
  app.add_option("--max-tasks", options.max_tasks, "tasks asked for per Lease (the coordinator caps it)")
      ->check(CLI::Range(1, 64));
  app.add_option("--id", f.id, "worker id (default: host-pid-random, unique per process)");
  app.add_option("--lease-wait-ms", options.lease_wait_ms, "how long one Lease call blocks when nothing is queued");
  app.add_option("--grace-s", options.grace_s,
                 "on SIGTERM, finish a tile that ends within this many seconds, else hand it back");
  CLI11_PARSE(app, argc, argv);

  ClientOptions client_opts;
  try {
    options.memory_budget_bytes = f.memory_budget.empty() ? default_memory_budget() : parse_bytes(f.memory_budget);
    client_opts = client_options(f, options.memory_budget_bytes);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "snell-worker: %s\n", e.what());
    return 2;
  }

  snell::v1::WorkerInfo me;
  me.set_host(host_name());
  me.set_worker_id(f.id.empty() ? make_worker_id(me.host()) : f.id);
  me.set_threads(uint32_t(options.threads));
  me.set_version("0.1.0");

  Client client(client_opts, me, stop);
  stop.on_request([&client] { client.cancel_lease(); });
  return Worker(client, stop, options).run();
}
