// The coordinators as the worker sees them: each RPC with a deadline and
// message limits that fit it, retried with capped exponential backoff while no
// coordinator answers, failing over from one address to the next. A lease is
// valid at every coordinator of the cluster (they share one Redis), so any of
// them may take the next call. Status codes are handled as the queue protocol
// says (proto/queue.proto): UNAVAILABLE is retried, UNAUTHENTICATED is logged
// and retried with backoff, PERMISSION_DENIED and NOT_FOUND drop the task,
// INVALID_ARGUMENT and RESOURCE_EXHAUSTED are not retried.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "caches.h"
#include "queue.grpc.pb.h"
#include "stop.h"

namespace snell::worker {

// What a call's status means for the worker (proto/queue.proto, "status codes").
enum class Reaction {
  Done,            // OK
  FailOver,        // UNAVAILABLE, DEADLINE_EXCEEDED: this coordinator is down or hung: the next one, with backoff
  Retry,           // CANCELLED, ABORTED: cut short (a coordinator stopping): again, with backoff
  Reauthenticate,  // UNAUTHENTICATED: log it, re-read the token file, retry with backoff; never fatal
  RetryAWhile,     // UNKNOWN, INTERNAL: an error inside the coordinator: retried for about a minute
  DropTask,        // PERMISSION_DENIED, NOT_FOUND: not this worker's lease, or its job is gone
  Refused,         // INVALID_ARGUMENT, RESOURCE_EXHAUSTED and the rest: not retried
};
Reaction reaction_to(grpc::StatusCode code);

struct ClientOptions {
  std::vector<std::string> coordinators;  // HOST:PORT, tried in order
  std::string token;                      // sent as `authorization: Bearer <token>` (empty: none)
  std::string token_file;                 // where the token came from: re-read when the coordinator refuses it
  // TLS: the coordinator is verified against tls_ca (PEM; empty: the system's
  // roots); with a certificate and key the worker presents them (mTLS).
  bool tls = false;
  std::string tls_ca, tls_cert, tls_key;
  uint64_t memory_budget_bytes = 0;  // reported in WorkerInfo
};

// A call that failed for good, with its status code.
class CallFailed : public std::runtime_error {
 public:
  CallFailed(const std::string& call, const grpc::Status& status);
  grpc::StatusCode code() const { return code_; }
  // The coordinator says the task is not this worker's, or its job is gone.
  bool drops_task() const;

 private:
  grpc::StatusCode code_;
};

// What a heartbeat says of one lease.
struct LeaseVerdict {
  bool keep_going = true;
  std::string reason;  // why not: "cancelled", "failed", "lease lost", "done", "job gone" ...
};

enum class Delivery {
  Accepted,  // the result is committed
  Stale,     // answered, but dropped: the lease was reclaimed or the task is done
  Dropped,   // PERMISSION_DENIED / NOT_FOUND: not this worker's lease, or the job is gone
  Refused,   // INVALID_ARGUMENT / RESOURCE_EXHAUSTED or another error not worth retrying
  GaveUp,    // still undelivered when give_up() said to stop trying
};

class Client final : public Source {
 public:
  Client(ClientOptions options, v1::WorkerInfo me, Stop& stop);

  // Up to max_tasks tasks, or none when none was queued within wait_ms or the worker is stopping.
  std::vector<v1::TileTask> lease(uint32_t wait_ms, uint32_t max_tasks, const std::vector<HeldPass>& held);
  // The scene of a task (throws CallFailed).
  v1::GetSceneReply scene(const v1::TileTask& task) override;
  // A blob's bytes (throws CallFailed, or OverBudget when larger than max_bytes).
  std::string blob(const std::string& sha256, const v1::TileTask& task, uint64_t max_bytes,
                   const std::atomic<bool>& cancel) override;
  // One heartbeat for every lease held, without retry (the next one comes
  // soon): a verdict per task, in order, or nullopt when it did not get through.
  std::optional<std::vector<LeaseVerdict>> heartbeat(const std::vector<v1::TileTask>& tasks);
  // Deliver a result, retrying while no coordinator can take it, until
  // give_up() says otherwise (checked between tries).
  struct Reported {
    Delivery delivery;
    std::string reason;  // why not accepted
    int tries = 0;
  };
  Reported report(const v1::TileResult& result, const std::function<bool()>& give_up);
  void release(const v1::TileTask& task);
  void fail(const v1::TileTask& task, const std::string& field, const std::string& message, bool transient);

  // Who the worker is, with its memory budget and current RSS.
  v1::WorkerInfo me() const;
  const std::string& worker_id() const { return me_.worker_id(); }
  // Cancel the blocking Lease in flight, if any (called when stop is requested).
  void cancel_lease();

 private:
  struct Endpoint {
    std::string target;
    std::shared_ptr<grpc::Channel> channel;
    std::unique_ptr<v1::TileQueue::Stub> stub;
    bool reachable = true;      // guarded by mutex_
    bool authenticated = true;  // guarded by mutex_
  };
  // Run call(stub, ctx) with a fresh context until it succeeds, fails for
  // good, or give_up() is true after a failure.
  template <typename Call>
  grpc::Status with_retry(Call call, const std::function<bool()>& give_up, std::chrono::milliseconds deadline);
  // Log changes of reachability and authentication; move on to the next
  // coordinator when this one does not answer. True when worth retrying.
  bool note(size_t endpoint, const grpc::Status& status);
  void prepare(grpc::ClientContext& ctx, std::chrono::milliseconds deadline);
  // An operator may have rotated the token: read the file again (mutex_ held).
  void reread_token();
  // Give up once stop was requested for longer than grace_s.
  std::function<bool()> after_stop(double grace_s) const;

  ClientOptions options_;  // options_.token guarded by mutex_
  v1::WorkerInfo me_;
  Stop& stop_;
  std::vector<Endpoint> endpoints_;
  std::atomic<size_t> active_{0};
  std::mutex mutex_;
  grpc::ClientContext* lease_context_ = nullptr;  // guarded by mutex_
};

// Worker ids are unique per process: host, pid and a random suffix.
std::string make_worker_id(const std::string& host);
std::string host_name();
// The worker token: the first line of `path` when given, else $SNELL_WORKER_TOKEN, else "".
std::string read_worker_token(const std::string& path);
// A whole file (TLS certificates and keys); throws naming the file.
std::string read_file(const std::string& path);
// "A,B" and repeated flags alike: every address, in order, without blanks.
std::vector<std::string> split_addresses(const std::vector<std::string>& flags);

}  // namespace snell::worker
