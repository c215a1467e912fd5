#include "worker.h"

#include <chrono>
#include <exception>

#include "log.h"

namespace snell::worker {

Reporter::Reporter(Client& client, double grace_s) : client_(client), grace_s_(grace_s), thread_([this] { run(); }) {}

Reporter::~Reporter() {
  {
    std::lock_guard lock(mutex_);
    closing_ = true;
  }
  changed_.notify_all();
  thread_.join();
}

void Reporter::submit(v1::TileResult result) {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return !waiting_ && !busy_; });
  waiting_ = std::move(result);
  changed_.notify_all();
}

void Reporter::flush() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return !waiting_ && !busy_; });
}

void Reporter::run() {
  for (;;) {
    v1::TileResult result;
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] { return waiting_ || closing_; });
      if (!waiting_) return;  // closing with nothing left to deliver
      result = std::move(*waiting_);
      waiting_.reset();
      busy_ = true;
    }
    // While shutting down, keep trying to deliver for the grace period only.
    const auto reply = client_.report(result, grace_s_);
    if (reply && reply->accepted()) ++accepted_;
    else if (reply) log("result of ", result.lease_id(), " dropped by the coordinator: ", reply->reason());
    {
      std::lock_guard lock(mutex_);
      busy_ = false;
    }
    changed_.notify_all();
  }
}

Worker::Worker(Client& client, Stop& stop, Options options)
    : client_(client), stop_(stop), options_(options), caches_(client), reporter_(client, options.grace_s) {}

int Worker::run() {
  log("worker ", client_.me().worker_id(), " started with ", client_.me().threads(), " threads");
  while (!stop_.requested()) {
    if (auto task = client_.lease(options_.lease_wait_ms)) process(*task);
  }
  reporter_.flush();
  log("worker ", client_.me().worker_id(), " stopped after ", reporter_.accepted(), " tiles");
  return 0;
}

void Worker::process(const v1::TileTask& task) {
  if (stop_.requested()) return client_.release(task);  // leased just as we were told to stop
  try {
    Renderer& renderer = caches_.renderer_for(task);
    const Rendered rendered = render(task, renderer);
    switch (rendered.cancelled) {
      case CancelReason::None: return report(task, rendered);
      case CancelReason::ShuttingDown:
        log("handing back ", task.lease_id(), ": ", rendered.detail);
        return client_.release(task);
      case CancelReason::LeaseLost:
        log("stopped ", task.lease_id(), ": ", rendered.detail);
        return;
    }
  } catch (const InputError& e) {
    // The renderer rejected the scene or parameters: that job fails, the worker goes on.
    log("job ", task.job_id(), " rejected by the renderer: ", e.what());
    client_.fail(task, e.field(), e.message(), false);
  } catch (const std::exception& e) {
    // Not the input's fault as far as we know (memory, transport): the task is
    // retried elsewhere, and only a task that keeps failing fails its job.
    log("task ", task.lease_id(), " failed: ", e.what());
    client_.fail(task, "", e.what(), true);
  }
}

Worker::Rendered Worker::render(const v1::TileTask& task, Renderer& renderer) {
  const auto& t = task.tile();
  const Rect rect{int(t.x()), int(t.y()), int(t.width()), int(t.height())};
  Rendered out{TileBuffer(rect), {}, CancelReason::None, {}};
  std::atomic<bool> cancel{false};
  const auto start = std::chrono::steady_clock::now();
  {
    Heartbeat heartbeat(client_, task, stop_, options_.grace_s, cancel);
    renderer.render(TileSpec{rect, task.first(), task.count(), task.seed()}, out.buffer, out.stats,
                    options_.threads, &cancel);
    out.cancelled = heartbeat.reason();
    if (out.cancelled != CancelReason::None) out.detail = heartbeat.detail();
  }
  out.stats.set_seconds(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  out.stats.set_integrator(integrator_name(task.integrator()));
  out.stats.set_samples(task.count());
  out.stats.set_nonfinite_samples(out.buffer.nonfinite());
  return out;
}

void Worker::report(const v1::TileTask& task, const Rendered& rendered) {
  v1::TileResult result;
  result.set_lease_id(task.lease_id());
  result.set_job_id(task.job_id());
  result.set_render_name(task.render_name());
  *result.mutable_tile() = task.tile();
  result.set_first(task.first());
  result.set_count(task.count());
  result.set_pass(task.pass());
  result.set_attempt(task.attempt());
  result.set_worker_id(client_.me().worker_id());
  result.mutable_sum()->Add(rendered.buffer.sum().begin(), rendered.buffer.sum().end());
  result.mutable_sum_sq()->Add(rendered.buffer.sum_sq().begin(), rendered.buffer.sum_sq().end());
  result.mutable_samples()->Add(rendered.buffer.samples().begin(), rendered.buffer.samples().end());
  *result.mutable_stats() = rendered.stats;
  reporter_.submit(std::move(result));
}

}  // namespace snell::worker
