#include "client.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "log.h"
#include "memory.h"

namespace snell::worker {
namespace {

using namespace std::chrono_literals;

constexpr auto kFirstBackoff = 100ms;
constexpr auto kMaxBackoff = 2s;  // a restarted coordinator is found within 2 s; a dead one costs a call per 2 s
// UNKNOWN / INTERNAL (an exception in the coordinator, e.g. while Redis is
// down): retried for about a minute, since a coordinator bug may not be transient.
constexpr int kUnknownErrorTries = 30;
constexpr size_t kMaxFailMessage = 32 << 10;

// Message limits per RPC, in bytes: what the largest legitimate message of
// each needs, so that no coordinator can make a worker take in more.
struct MethodLimit {
  const char* method;
  int request, response;
};
constexpr MethodLimit kLimits[] = {
    {"Lease", 64 << 10, 4 << 20},       // worker info and held passes; a batch of tasks of a few hundred bytes each
    {"GetScene", 4 << 10, 320 << 20},   // a scene with inline meshes: the coordinator accepts uploads up to 256 MB
    {"GetBlob", 4 << 10, 4 << 20},      // one chunk (the coordinator sends 1 MB)
    {"Heartbeat", 256 << 10, 1 << 20},  // a lease id and attempt per held lease, and a state each back
    {"Report", 4 << 20, 64 << 10},      // a 256x256 tile (the largest) is 3.4 MB of sums
    {"Release", 16 << 10, 16 << 10},
    {"Fail", 64 << 10, 16 << 10},
};
// The coordinator takes at most this many held passes in a Lease (pass affinity needs the recent ones).
constexpr size_t kMaxPhotonMaps = 256;
constexpr size_t kMaxFieldPath = 1024;

std::string service_config() {
  std::ostringstream json;
  json << R"({"methodConfig": [)";
  bool first = true;
  for (const auto& l : kLimits) {
    json << (first ? "" : ",") << R"({"name": [{"service": "snell.v1.TileQueue", "method": ")" << l.method
         << R"("}], "maxRequestMessageBytes": )" << l.request << R"(, "maxResponseMessageBytes": )" << l.response
         << "}";
    first = false;
  }
  json << "]}";
  return json.str();
}

std::shared_ptr<grpc::ChannelCredentials> credentials(const ClientOptions& o) {
  if (!o.tls) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = o.tls_ca;  // empty: the system's roots
  ssl.pem_private_key = o.tls_key;
  ssl.pem_cert_chain = o.tls_cert;
  return grpc::SslCredentials(ssl);
}

std::shared_ptr<grpc::Channel> make_channel(const std::string& target, const ClientOptions& o) {
  grpc::ChannelArguments args;
  int largest_request = 0, largest_response = 0;
  for (const auto& l : kLimits) {
    largest_request = std::max(largest_request, l.request);
    largest_response = std::max(largest_response, l.response);
  }
  args.SetMaxSendMessageSize(largest_request);
  args.SetMaxReceiveMessageSize(largest_response);
  args.SetServiceConfigJSON(service_config());  // the limit of each method, within those
  // gRPC's own reconnect backoff grows to 2 minutes; keep it short so a
  // restarted coordinator is found again within a second or two.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  return grpc::CreateCustomChannel(target, credentials(o), args);
}

}  // namespace

Reaction reaction_to(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return Reaction::Done;
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:  // a coordinator that hangs is as good as gone
      return Reaction::FailOver;
    case grpc::StatusCode::CANCELLED:  // a coordinator cancels calls in flight when it stops
    case grpc::StatusCode::ABORTED:
      return Reaction::Retry;
    case grpc::StatusCode::UNAUTHENTICATED:
      return Reaction::Reauthenticate;
    case grpc::StatusCode::UNKNOWN:
    case grpc::StatusCode::INTERNAL:
      return Reaction::RetryAWhile;
    case grpc::StatusCode::PERMISSION_DENIED:
    case grpc::StatusCode::NOT_FOUND:
      return Reaction::DropTask;
    default:  // INVALID_ARGUMENT, RESOURCE_EXHAUSTED, UNIMPLEMENTED, ...
      return Reaction::Refused;
  }
}

namespace {

bool final(Reaction r) { return r == Reaction::Done || r == Reaction::DropTask || r == Reaction::Refused; }

void set_deadline(grpc::ClientContext& ctx, std::chrono::milliseconds d) {
  ctx.set_deadline(std::chrono::system_clock::now() + d);
}

}  // namespace

CallFailed::CallFailed(const std::string& call, const grpc::Status& status)
    : std::runtime_error(call + ": " + status.error_message()), code_(status.error_code()) {}

bool CallFailed::drops_task() const { return reaction_to(code_) == Reaction::DropTask; }

Client::Client(ClientOptions options, v1::WorkerInfo me, Stop& stop)
    : options_(std::move(options)), me_(std::move(me)), stop_(stop) {
  if (options_.coordinators.empty()) throw std::invalid_argument("no coordinator address");
  for (const auto& target : options_.coordinators) {
    Endpoint e;
    e.target = target;
    e.channel = make_channel(target, options_);
    e.stub = v1::TileQueue::NewStub(e.channel);
    endpoints_.push_back(std::move(e));
  }
}

v1::WorkerInfo Client::me() const {
  v1::WorkerInfo me = me_;
  me.set_memory_budget_bytes(options_.memory_budget_bytes);
  me.set_rss_bytes(resident_bytes());
  return me;
}

void Client::prepare(grpc::ClientContext& ctx, std::chrono::milliseconds deadline) {
  set_deadline(ctx, deadline);
  std::lock_guard lock(mutex_);
  if (!options_.token.empty()) ctx.AddMetadata("authorization", "Bearer " + options_.token);
}

void Client::reread_token() {
  if (options_.token_file.empty()) return;
  try {
    std::string token = read_worker_token(options_.token_file);
    if (token == options_.token) return;
    options_.token = std::move(token);
    log("read a new worker token from ", options_.token_file);
  } catch (const std::exception& e) {
    log(e.what());
  }
}

std::function<bool()> Client::after_stop(double grace_s) const {
  return [this, grace_s] { return stop_.requested() && stop_.seconds_since() >= grace_s; };
}

template <typename Call>
grpc::Status Client::with_retry(Call call, const std::function<bool()>& give_up, std::chrono::milliseconds deadline) {
  auto backoff = std::chrono::duration_cast<std::chrono::milliseconds>(kFirstBackoff);
  size_t failed_in_a_row = 0;
  int unknown = 0;
  while (true) {
    const size_t i = active_.load() % endpoints_.size();
    grpc::ClientContext ctx;
    prepare(ctx, deadline);
    const grpc::Status status = call(*endpoints_[i].stub, ctx);
    if (!note(i, status)) return status;
    const Reaction reaction = reaction_to(status.error_code());
    if (reaction == Reaction::RetryAWhile && ++unknown >= kUnknownErrorTries) return status;
    if (give_up()) return status;
    // Every coordinator once, without waiting, before backing off.
    if (reaction == Reaction::FailOver && ++failed_in_a_row % endpoints_.size() != 0) continue;
    if (reaction == Reaction::Retry || reaction == Reaction::RetryAWhile)  // the others are logged by note()
      log("coordinator call failed (", status.error_message(), "); retrying");
    stop_.wait_for(backoff);
    backoff = std::min<std::chrono::milliseconds>(backoff * 2, kMaxBackoff);
  }
}

bool Client::note(size_t i, const grpc::Status& status) {
  Endpoint& e = endpoints_[i];
  const Reaction reaction = reaction_to(status.error_code());
  std::lock_guard lock(mutex_);
  if (final(reaction)) {  // an answer: reachable, and past authentication
    if (!e.reachable) log("coordinator ", e.target, " reachable again");
    if (!e.authenticated) log("coordinator ", e.target, " accepts the worker's credentials again");
    e.reachable = e.authenticated = true;
    return false;
  }
  if (status.error_code() == grpc::StatusCode::UNAVAILABLE) {
    if (e.reachable) log("coordinator ", e.target, " unreachable (", status.error_message(), "); retrying with backoff");
    e.reachable = false;
  }
  if (reaction == Reaction::Reauthenticate) {
    // An operator may be rotating tokens or certificates: never fatal.
    if (e.authenticated)
      log("coordinator ", e.target, " refused the worker's credentials (", status.error_message(),
          "); check --token-file / $SNELL_WORKER_TOKEN or the client certificate; retrying with backoff");
    e.authenticated = false;
    reread_token();
  }
  if (reaction == Reaction::FailOver && endpoints_.size() > 1) {
    const size_t next = (i + 1) % endpoints_.size();
    size_t expected = i;
    // Said once per move to a coordinator believed up, not on every round while all are down.
    if (active_.compare_exchange_strong(expected, next) && endpoints_[next].reachable)
      log("failing over to coordinator ", endpoints_[next].target);
  }
  return true;
}

std::vector<v1::TileTask> Client::lease(uint32_t wait_ms, uint32_t max_tasks, const std::vector<HeldPass>& held) {
  v1::LeaseRequest request;
  *request.mutable_worker() = me();
  request.set_wait_ms(wait_ms);
  request.set_max_tasks(max_tasks);
  // The most recent passes, if there are more than the coordinator takes.
  for (size_t i = held.size() > kMaxPhotonMaps ? held.size() - kMaxPhotonMaps : 0; i < held.size(); ++i) {
    auto* ref = request.add_photon_maps();
    ref->set_job_id(held[i].job_id);
    ref->set_render_name(held[i].render_name);
    ref->set_pass(held[i].pass);
  }
  v1::LeaseReply reply;
  const auto status = with_retry(
      [&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) {
        {
          std::lock_guard lock(mutex_);
          if (stop_.requested()) return grpc::Status(grpc::StatusCode::CANCELLED, "stopping");
          lease_context_ = &ctx;
        }
        auto s = stub.Lease(&ctx, request, &reply);
        std::lock_guard lock(mutex_);
        lease_context_ = nullptr;
        return s;
      },
      [this] { return stop_.requested(); }, std::chrono::milliseconds(wait_ms) + 10s);
  if (!status.ok()) {
    if (!stop_.requested()) log("lease failed: ", status.error_message());
    return {};
  }
  return {reply.tasks().begin(), reply.tasks().end()};
}

void Client::cancel_lease() {
  std::lock_guard lock(mutex_);
  if (lease_context_) lease_context_->TryCancel();
}

v1::GetSceneReply Client::scene(const v1::TileTask& task) {
  v1::GetSceneRequest request;
  request.set_scene_id(task.scene_id());
  request.set_lease_id(task.lease_id());
  v1::GetSceneReply reply;
  const auto status = with_retry(
      [&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) { return stub.GetScene(&ctx, request, &reply); },
      after_stop(0), 10min);
  if (!status.ok()) throw CallFailed("GetScene " + task.scene_id(), status);
  return reply;
}

std::string Client::blob(const std::string& sha256, const v1::TileTask& task, uint64_t max_bytes,
                         const std::atomic<bool>& cancel) {
  v1::GetBlobRequest request;
  request.set_sha256(sha256);
  request.set_lease_id(task.lease_id());
  std::string data;
  bool too_large = false;
  const auto status = with_retry(
      [&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) {
        data.clear();
        auto reader = stub.GetBlob(&ctx, request);
        v1::BlobChunk chunk;
        while (reader->Read(&chunk)) {
          // Stop at the first chunk that says (or shows) the blob cannot fit.
          if (std::max<uint64_t>(chunk.total_size(), data.size() + chunk.data().size()) > max_bytes) {
            too_large = true;
            max_bytes = std::max<uint64_t>(chunk.total_size(), data.size() + chunk.data().size());
            ctx.TryCancel();
          }
          if (too_large || cancel) {
            ctx.TryCancel();
            break;
          }
          if (data.empty()) data.reserve(chunk.total_size());
          data += chunk.data();
        }
        const grpc::Status s = reader->Finish();
        return too_large || cancel ? grpc::Status::OK : s;
      },
      [&] { return cancel.load() || after_stop(0)(); }, 10min);
  if (too_large)
    throw OverBudget("", "takes " + megabytes(max_bytes) + ", more than the worker's memory budget of " +
                             megabytes(options_.memory_budget_bytes) + " has room for",
                     max_bytes, options_.memory_budget_bytes);
  if (!status.ok()) throw CallFailed("GetBlob " + sha256, status);
  return data;
}

std::optional<std::vector<LeaseVerdict>> Client::heartbeat(const std::vector<v1::TileTask>& tasks) {
  v1::HeartbeatRequest request;
  *request.mutable_worker() = me();
  uint32_t interval_ms = UINT32_MAX;
  for (const auto& task : tasks) {
    auto* ref = request.add_leases();
    ref->set_lease_id(task.lease_id());
    ref->set_attempt(task.attempt());
    interval_ms = std::min(interval_ms, task.heartbeat_ms());
  }
  v1::HeartbeatReply reply;
  const size_t i = active_.load() % endpoints_.size();
  grpc::ClientContext ctx;
  prepare(ctx, std::chrono::milliseconds(std::max<uint32_t>(interval_ms, 1000)));
  const auto status = endpoints_[i].stub->Heartbeat(&ctx, request, &reply);
  note(i, status);
  std::vector<LeaseVerdict> verdicts;
  if (status.ok() && reply.leases_size() == int(tasks.size())) {
    for (int k = 0; k < reply.leases_size(); ++k) {
      const v1::LeaseState& state = reply.leases(k);
      if (state.lease_id() != tasks[k].lease_id()) return std::nullopt;  // not an answer to what we asked
      verdicts.push_back({state.keep_going(), state.reason()});
    }
    return verdicts;
  }
  if (status.ok()) {
    log("heartbeat answered ", reply.leases_size(), " leases of ", tasks.size(), "; ignored");
    return std::nullopt;
  }
  // Not this worker's leases (or its identity is wrong): none of them is worth finishing.
  if (CallFailed("", status).drops_task())
    return std::vector<LeaseVerdict>(tasks.size(), LeaseVerdict{false, "lease lost: " + status.error_message()});
  return std::nullopt;
}

Client::Reported Client::report(const v1::TileResult& result, const std::function<bool()>& give_up) {
  v1::ReportReply reply;
  Reported out{Delivery::GaveUp, "", 0};
  const auto status = with_retry(
      [&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) {
        if (++out.tries == 2) log("keeping the result of ", result.lease_id(), " until a coordinator takes it");
        return stub.Report(&ctx, result, &reply);
      },
      give_up, 60s);
  out.reason = status.ok() ? reply.reason() : status.error_message();
  if (status.ok()) out.delivery = reply.accepted() ? Delivery::Accepted : Delivery::Stale;
  else if (CallFailed("", status).drops_task()) out.delivery = Delivery::Dropped;
  else if (final(reaction_to(status.error_code())) || reaction_to(status.error_code()) == Reaction::RetryAWhile)
    out.delivery = Delivery::Refused;
  return out;
}

void Client::release(const v1::TileTask& task) {
  v1::ReleaseRequest request;
  request.set_lease_id(task.lease_id());
  request.set_attempt(task.attempt());
  *request.mutable_worker() = me();
  v1::ReleaseReply reply;
  // A release is a courtesy: if it fails the lease times out and is reclaimed anyway.
  with_retry([&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) { return stub.Release(&ctx, request, &reply); },
             after_stop(2.0), 5s);
}

void Client::fail(const v1::TileTask& task, const std::string& field, const std::string& message, bool transient) {
  v1::FailRequest request;
  request.set_lease_id(task.lease_id());
  request.set_attempt(task.attempt());
  request.set_job_id(task.job_id());
  request.set_field(field.substr(0, kMaxFieldPath));
  request.set_message(message.substr(0, kMaxFailMessage));
  request.set_transient(transient);
  *request.mutable_worker() = me();
  v1::FailReply reply;
  with_retry([&](v1::TileQueue::Stub& stub, grpc::ClientContext& ctx) { return stub.Fail(&ctx, request, &reply); },
             after_stop(2.0), 10s);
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

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read " + path);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

std::vector<std::string> split_addresses(const std::vector<std::string>& flags) {
  std::vector<std::string> out;
  for (const auto& flag : flags) {
    std::stringstream in(flag);
    std::string item;
    while (std::getline(in, item, ','))
      if (!item.empty()) out.push_back(item);
  }
  return out;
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
