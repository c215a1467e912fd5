#include "worker.h"

#include <bit>
#include <chrono>
#include <exception>

#include "log.h"
#include "memory.h"

namespace snell::worker {
namespace {

// The queue protocol's sums are little-endian bytes: on this (little-endian)
// machine, one copy of the array's memory, with no per-element conversion.
static_assert(std::endian::native == std::endian::little, "TileResult bytes are little-endian");

template <typename T>
void set_little_endian(std::string& out, const std::vector<T>& values) {
  out.assign(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(T));
}

}  // namespace

Worker::Worker(Client& client, Stop& stop, Options options)
    : client_(client),
      stop_(stop),
      options_(options),
      caches_(client, options.memory_budget_bytes, options.max_build_s),
      heartbeat_([&client](const std::vector<v1::TileTask>& tasks) { return client.heartbeat(tasks); }, stop,
                 options.grace_s),
      reporter_(client, heartbeat_, stop, options.grace_s, options.max_tasks) {
  heartbeat_.start();
}

int Worker::run() {
  log("worker ", client_.worker_id(), " started with ", options_.threads, " threads, a memory budget of ",
      megabytes(options_.memory_budget_bytes), ", up to ", options_.max_tasks, " tasks per lease");
  while (!stop_.requested()) {
    const auto tasks = client_.lease(options_.lease_wait_ms, options_.max_tasks, caches_.held_passes());
    std::vector<std::shared_ptr<Held>> batch;
    for (const auto& task : tasks) {
      batch.push_back(std::make_shared<Held>(task));
      heartbeat_.hold(batch.back());  // waiting its turn is holding it too
    }
    for (size_t i = 0; i < batch.size(); ++i) process(batch[i], i + 1 < batch.size());
  }
  reporter_.flush();
  log("worker ", client_.worker_id(), " stopped after ", reporter_.accepted(), " tiles in ", reporter_.calls(),
      " report calls");
  return 0;
}

void Worker::process(const std::shared_ptr<Held>& lease, bool more_coming) {
  const v1::TileTask& task = lease->task();
  if (stop_.requested() && lease->ending() == Ending::None)
    lease->end(Ending::ShuttingDown, "leased as the worker was told to stop");
  if (lease->ending() != Ending::None) return finish_ended(*lease);
  try {
    render_and_report(lease, more_coming);
  } catch (const CallFailed& e) {
    if (lease->ending() != Ending::None) return finish_ended(*lease);
    if (!e.drops_task()) return fail(*lease, "", e.what(), true);
    log("dropping ", task.lease_id(), ": ", e.what());  // not ours, or its job is gone
    heartbeat_.drop(*lease);
  } catch (const BuildAborted& e) {
    // Over this worker's time or memory budget for a build: maybe not on another
    // worker, so it costs a try; a scene that keeps failing fails its job with this.
    log("scene of ", task.lease_id(), " not built: ", e.what());
    std::string message = e.what();
    if (!e.field().empty() && message.rfind(e.field() + ": ", 0) == 0) message.erase(0, e.field().size() + 2);
    fail(*lease, e.field(), message, true);
  } catch (const OverBudget& e) {
    // Beyond the whole budget it never fits this worker; otherwise another try may find room.
    log("task ", task.lease_id(), " over the memory budget: ", e.what());
    fail(*lease, e.field(), e.message(), e.ever_fits());
  } catch (const InputError& e) {
    // The renderer rejected the scene or parameters: that job fails, the worker goes on.
    log("job ", task.job_id(), " rejected by the renderer: ", e.what());
    fail(*lease, e.field(), e.message(), false);
  } catch (const std::exception& e) {
    // Not the input's fault as far as we know (memory, transport): the task is
    // retried elsewhere, and only a task that keeps failing fails its job.
    log("task ", task.lease_id(), " failed: ", e.what());
    fail(*lease, "", e.what(), true);
  }
}

void Worker::render_and_report(const std::shared_ptr<Held>& lease, bool more_coming) {
  const auto prepared = caches_.prepare(lease->task(), lease->cancel());
  if (!prepared || lease->ending() != Ending::None) return finish_ended(*lease);
  const Rendered rendered = render(*lease, *prepared->renderer);
  if (lease->ending() != Ending::None) return finish_ended(*lease);
  // The reporter lets go of the lease once delivered.
  reporter_.submit(lease, result_of(lease->task(), rendered), more_coming);
}

void Worker::finish_ended(Held& lease) {
  heartbeat_.drop(lease);
  if (lease.ending() == Ending::ShuttingDown) {
    log("handing back ", lease.lease_id(), ": ", lease.detail());
    client_.release(lease.task());
  } else {
    log("stopped ", lease.lease_id(), ": ", lease.detail());
  }
}

void Worker::fail(Held& lease, const std::string& field, const std::string& message, bool transient) {
  heartbeat_.drop(lease);
  client_.fail(lease.task(), field, message, transient);
}

Worker::Rendered Worker::render(const Held& lease, Renderer& renderer) {
  const v1::TileTask& task = lease.task();
  const auto& t = task.tile();
  const Rect rect{int(t.x()), int(t.y()), int(t.width()), int(t.height())};
  Rendered out{TileBuffer(rect), {}};
  const auto start = std::chrono::steady_clock::now();
  renderer.render(TileSpec{rect, task.first(), task.count(), task.seed()}, out.buffer, out.stats, options_.threads,
                  &lease.cancel());
  out.stats.set_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  out.stats.set_integrator(integrator_name(task.integrator()));
  out.stats.set_samples(task.count());
  out.stats.set_nonfinite_samples(out.buffer.nonfinite());
  return out;
}

v1::TileResult Worker::result_of(const v1::TileTask& task, const Rendered& rendered) const {
  v1::TileResult result;
  result.set_lease_id(task.lease_id());
  result.set_job_id(task.job_id());
  result.set_render_name(task.render_name());
  *result.mutable_tile() = task.tile();
  result.set_first(task.first());
  result.set_count(task.count());
  result.set_pass(task.pass());
  result.set_attempt(task.attempt());
  result.set_worker_id(client_.worker_id());
  set_little_endian(*result.mutable_sum(), rendered.buffer.sum());
  set_little_endian(*result.mutable_sum_sq(), rendered.buffer.sum_sq());
  set_little_endian(*result.mutable_samples(), rendered.buffer.samples());
  set_little_endian(*result.mutable_replica_sum(), rendered.buffer.replica_sum());
  *result.mutable_stats() = rendered.stats;
  return result;
}

}  // namespace snell::worker
