#include "client.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <random>
#include <stdexcept>
#include <thread>

#include "log.h"

namespace snell::worker {
namespace {

using namespace std::chrono_literals;

constexpr int kMaxMessage = 512 << 20;  // big inline meshes and tiles exceed gRPC's 4 MB default
constexpr auto kFirstBackoff = 100ms;
constexpr auto kMaxBackoff = 2s;  // a restarted coordinator is found within 2 s; a dead one costs a call per 2 s

std::shared_ptr<grpc::Channel> make_channel(const std::string& target) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessage);
  args.SetMaxSendMessageSize(kMaxMessage);
  // gRPC's own reconnect backoff grows to 2 minutes; keep it short so a
  // restarted coordinator is found again within a second or two.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  return grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args);
}

// Worth retrying: the coordinator is down, restarting (it cancels calls in flight
// when it stops) or overloaded. A Lease the worker cancels itself on shutdown is
// not retried: with_retry gives up once stop was requested.
bool retryable(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE || s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED ||
         s.error_code() == grpc::StatusCode::CANCELLED ||
         s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED || s.error_code() == grpc::StatusCode::ABORTED ||
         s.error_code() == grpc::StatusCode::UNKNOWN || s.error_code() == grpc::StatusCode::INTERNAL;
}

void set_deadline(grpc::ClientContext& ctx, std::chrono::milliseconds d) {
  ctx.set_deadline(std::chrono::system_clock::now() + d);
}

}  // namespace

Client::Client(const std::string& target, v1::WorkerInfo me, Stop& stop, std::string token)
    : me_(std::move(me)), stop_(stop), channel_(make_channel(target)), stub_(v1::TileQueue::NewStub(channel_)),
      target_(target), token_(std::move(token)) {}

void Client::prepare(grpc::ClientContext& ctx, std::chrono::milliseconds deadline) const {
  set_deadline(ctx, deadline);
  if (!token_.empty()) ctx.AddMetadata("authorization", "Bearer " + token_);
}

template <typename Call>
grpc::Status Client::with_retry(Call call, double give_up_after_stop_s, std::chrono::milliseconds deadline) {
  auto backoff = std::chrono::duration_cast<std::chrono::milliseconds>(kFirstBackoff);
  while (true) {
    grpc::ClientContext ctx;
    prepare(ctx, deadline);
    const grpc::Status status = call(ctx);
    note(status);
    if (status.ok() || !retryable(status)) return status;
    if (stop_.requested() && stop_.seconds_since() >= give_up_after_stop_s) return status;
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE)  // unreachability is logged by note()
      log("coordinator call failed (", status.error_message(), "); retrying");
    stop_.wait_for(backoff);
    backoff = std::min<std::chrono::milliseconds>(backoff * 2, kMaxBackoff);
  }
}

void Client::note(const grpc::Status& status) {
  // Only a success shows the coordinator is back; other errors (a call cancelled
  // by a server shutting down, a deadline) leave the state as it was.
  if (!status.ok() && status.error_code() != grpc::StatusCode::UNAVAILABLE) return;
  const bool reachable = status.ok();
  std::lock_guard lock(mutex_);
  if (reachable == reachable_) return;
  reachable_ = reachable;
  if (reachable) log("coordinator ", target_, " reachable again");
  else log("coordinator ", target_, " unreachable (", status.error_message(), "); retrying with backoff");
}

std::optional<v1::TileTask> Client::lease(uint32_t wait_ms) {
  v1::LeaseRequest request;
  *request.mutable_worker() = me_;
  request.set_wait_ms(wait_ms);
  v1::LeaseReply reply;
  const auto status = with_retry(
      [&](grpc::ClientContext& ctx) {
        {
          std::lock_guard lock(mutex_);
          if (stop_.requested()) return grpc::Status(grpc::StatusCode::CANCELLED, "stopping");
          lease_context_ = &ctx;
        }
        auto s = stub_->Lease(&ctx, request, &reply);
        std::lock_guard lock(mutex_);
        lease_context_ = nullptr;
        return s;
      },
      0.0, std::chrono::milliseconds(wait_ms) + 10s);
  if (!status.ok()) {
    if (status.error_code() != grpc::StatusCode::CANCELLED)
      log("lease failed: ", status.error_message());
    return std::nullopt;
  }
  if (!reply.has_task()) return std::nullopt;
  return reply.task();
}

void Client::cancel_lease() {
  std::lock_guard lock(mutex_);
  if (lease_context_) lease_context_->TryCancel();
}

v1::GetSceneReply Client::get_scene(const std::string& scene_id) {
  v1::GetSceneRequest request;
  request.set_scene_id(scene_id);
  v1::GetSceneReply reply;
  const auto status =
      with_retry([&](grpc::ClientContext& ctx) { return stub_->GetScene(&ctx, request, &reply); }, 0.0, 60s);
  if (!status.ok()) throw std::runtime_error("GetScene " + scene_id + ": " + status.error_message());
  return reply;
}

std::string Client::get_blob(const std::string& sha256) {
  v1::GetBlobRequest request;
  request.set_sha256(sha256);
  std::string data;
  const auto status = with_retry(
      [&](grpc::ClientContext& ctx) {
        data.clear();
        auto reader = stub_->GetBlob(&ctx, request);
        v1::BlobChunk chunk;
        while (reader->Read(&chunk)) {
          if (data.empty()) data.reserve(chunk.total_size());
          data += chunk.data();
        }
        return reader->Finish();
      },
      0.0, 10min);
  if (!status.ok()) throw std::runtime_error("GetBlob " + sha256 + ": " + status.error_message());
  return data;
}

std::optional<v1::HeartbeatReply> Client::heartbeat(const v1::TileTask& task) {
  v1::HeartbeatRequest request;
  request.set_lease_id(task.lease_id());
  request.set_attempt(task.attempt());
  *request.mutable_worker() = me_;
  v1::HeartbeatReply reply;
  grpc::ClientContext ctx;
  prepare(ctx, std::chrono::milliseconds(std::max<uint32_t>(task.heartbeat_ms(), 1000)));
  const auto status = stub_->Heartbeat(&ctx, request, &reply);
  note(status);
  if (!status.ok()) return std::nullopt;
  return reply;
}

std::optional<v1::ReportReply> Client::report(const v1::TileResult& result, double give_up_after_stop_s) {
  v1::ReportReply reply;
  const auto status = with_retry([&](grpc::ClientContext& ctx) { return stub_->Report(&ctx, result, &reply); },
                                 give_up_after_stop_s, 60s);
  if (!status.ok()) {
    log("report of ", result.lease_id(), " not delivered: ", status.error_message());
    return std::nullopt;
  }
  return reply;
}

void Client::release(const v1::TileTask& task) {
  v1::ReleaseRequest request;
  request.set_lease_id(task.lease_id());
  request.set_attempt(task.attempt());
  *request.mutable_worker() = me_;
  v1::ReleaseReply reply;
  // A release is a courtesy: if it fails the lease times out and is reclaimed anyway.
  with_retry([&](grpc::ClientContext& ctx) { return stub_->Release(&ctx, request, &reply); }, 2.0, 5s);
}

void Client::fail(const v1::TileTask& task, const std::string& field, const std::string& message, bool transient) {
  v1::FailRequest request;
  request.set_lease_id(task.lease_id());
  request.set_attempt(task.attempt());
  request.set_job_id(task.job_id());
  request.set_field(field);
  request.set_message(message);
  request.set_transient(transient);
  *request.mutable_worker() = me_;
  v1::FailReply reply;
  with_retry([&](grpc::ClientContext& ctx) { return stub_->Fail(&ctx, request, &reply); }, 2.0, 10s);
}

std::string read_worker_token(const std::string& path) {
  if (path.empty()) {
    const char* env = std::getenv("SNELL_WORKER_TOKEN");
    return env ? env : "";
  }
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot read the worker token file " + path);
  std::string token;
  std::getline(in, token);
  while (!token.empty() && std::isspace(static_cast<unsigned char>(token.back()))) token.pop_back();
  return token;
}

std::string host_name() {
  char buf[256] = {};
  gethostname(buf, sizeof buf - 1);
  return buf;
}

std::string make_worker_id(const std::string& host) {
  std::random_device rd;
  const uint32_t suffix = std::uniform_int_distribution<uint32_t>()(rd);
  char hex[9];
  std::snprintf(hex, sizeof hex, "%08x", suffix);
  return host + "-" + std::to_string(getpid()) + "-" + hex;
}

}  // namespace snell::worker
