// The coordinator as the worker sees it: each RPC with a deadline, retried with
// capped exponential backoff while the coordinator is unreachable (forever,
// unless the worker is stopping), logging once per change of reachability.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "queue.grpc.pb.h"
#include "stop.h"

namespace snell::worker {

class Client {
 public:
  // `token`: the worker token sent as `authorization: Bearer <token>` on every
  // call (empty: none, for a coordinator without authentication).
  Client(const std::string& target, v1::WorkerInfo me, Stop& stop, std::string token = "");

  // A task, or nothing when none was queued within wait_ms or the worker is stopping.
  std::optional<v1::TileTask> lease(uint32_t wait_ms);
  // The scene (throws if the coordinator does not know it).
  v1::GetSceneReply get_scene(const std::string& scene_id);
  // A blob's bytes, concatenated from its chunks.
  std::string get_blob(const std::string& sha256);
  // One heartbeat, no retry (the next one comes soon); nullopt when it did not get through.
  std::optional<v1::HeartbeatReply> heartbeat(const v1::TileTask& task);
  // Deliver a result; retried until delivered, or until `give_up_after_stop_s` after stop.
  std::optional<v1::ReportReply> report(const v1::TileResult& result, double give_up_after_stop_s);
  void release(const v1::TileTask& task);
  void fail(const v1::TileTask& task, const std::string& field, const std::string& message, bool transient);

  const v1::WorkerInfo& me() const { return me_; }
  // Cancel the blocking Lease in flight, if any (called when stop is requested).
  void cancel_lease();

 private:
  // Run `call` with a fresh context until it succeeds, fails for good, or stop
  // has been requested for longer than `give_up_after_stop_s`.
  template <typename Call>
  grpc::Status with_retry(Call call, double give_up_after_stop_s, std::chrono::milliseconds deadline);
  void note(const grpc::Status& status);
  // A fresh call's deadline and credentials.
  void prepare(grpc::ClientContext& ctx, std::chrono::milliseconds deadline) const;

  v1::WorkerInfo me_;
  Stop& stop_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::TileQueue::Stub> stub_;
  std::mutex mutex_;
  grpc::ClientContext* lease_context_ = nullptr;  // guarded by mutex_
  bool reachable_ = true;                          // guarded by mutex_
  std::string target_;
  std::string token_;
};

// Worker ids are unique per process: host, pid and a random suffix.
std::string make_worker_id(const std::string& host);
std::string host_name();
// The worker token: the first line of `path` when given, else $SNELL_WORKER_TOKEN, else "".
std::string read_worker_token(const std::string& path);

}  // namespace snell::worker
