#include "integrators/path.h"

#include <algorithm>
#include <mutex>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>

namespace snell {

PathSettings path_settings(const v1::Integrator& config) {
  const v1::PathParams& p = config.pt();
  return {p.max_depth(), p.rr_depth(), p.split(), p.eta_scaling()};
}

// Each render thread keeps its batch from tile to tile: its memory is the
// budget per thread, allocated once.
struct PathTracer::Batches {
  tbb::enumerable_thread_specific<std::unique_ptr<PathBatch>> per_thread;
};

PathTracer::PathTracer(std::shared_ptr<const Scene> scene, const v1::Integrator& config, const BatchOptions& batch)
    : Renderer(std::move(scene)),
      config_(config),
      settings_(path_settings(config)),
      batch_(batch),
      kernel_scene_(*scene_),
      batches_(std::make_unique<Batches>()) {}

PathTracer::~PathTracer() = default;

void PathTracer::render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
                        const std::atomic<bool>* cancel) {
  std::mutex merge;
  Counters total;
  uint64_t batch_bytes = 0;
  // Rows go to threads in blocks; the image does not depend on how (path_batch.h).
  auto rows = [&](const tbb::blocked_range<int>& range) {
    ScopedFlushDenormals ftz;
    std::unique_ptr<PathBatch>& batch = batches_->per_thread.local();
    if (!batch) batch = std::make_unique<PathBatch>(*scene_, kernel_scene_, settings_, batch_);
    Counters local;
    const Rect rect{spec.rect.x, range.begin(), spec.rect.width, range.end() - range.begin()};
    batch->run({rect, spec.first, spec.count, spec.seed}, out, cancel, local);
    std::lock_guard lock(merge);
    total += local;
    batch_bytes = std::max<uint64_t>(batch_bytes, batch->bytes());
  };
  const tbb::blocked_range<int> all(spec.rect.y, spec.rect.y + spec.rect.height);
  if (threads == 1) {
    rows(all);
  } else {
    // Blocks of a few rows: enough of them to balance the threads, each long
    // enough to keep its batch full.
    const int grain = std::max(1, spec.rect.height / 16);
    run_in_arena(threads, [&] {
      tbb::parallel_for(tbb::blocked_range<int>(all.begin(), all.end(), size_t(grain)), rows);
    });
  }
  out.count_nonfinite(total.nonfinite);
  stats.set_camera_paths(stats.camera_paths() + total.camera_paths);
  stats.set_rays(stats.rays() + total.rays);
  stats.set_path_state_bytes(std::max<uint64_t>(stats.path_state_bytes(), batch_bytes));
}

}  // namespace snell
