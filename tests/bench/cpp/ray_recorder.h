// The rays the path tracer really traces, recorded through its own batched
// loop (the RayLog hook of integrators/ray_queue.h) in the order and in the
// streams it hands them to Embree, for replay against the bare BVH.
#pragma once

#include <cstdint>
#include <vector>

#include "integrators/ray_queue.h"
#include "scene/scene.h"

namespace snell::bench {

struct RecordedRay {
  Vec3 o, d;
  float t_far;
};

// One stream as the renderer passed it to Embree: rays [first, first + count)
// of `intersect` or `occluded`.
struct RecordedStream {
  RayKind kind;
  size_t first, count;
};

struct RecordedRays {
  std::vector<RecordedRay> intersect;  // closest-hit rays, in trace order
  std::vector<RecordedRay> occluded;   // shadow rays, in trace order
  std::vector<RecordedStream> streams;
  uint64_t camera_paths = 0;
  uint64_t rays = 0;  // as the renderer counted them
};

struct RecorderOptions {
  uint32_t spp = 1;  // camera samples per pixel recorded, over the whole image
  uint64_t seed = 0;
  int tile_size = 32;  // render_image's default
};

// Render the image with the path tracer, tile by tile on one thread, and record every ray.
RecordedRays record_rays(const std::shared_ptr<const Scene>& scene, const v1::Integrator& config,
                         const RecorderOptions& options);

}  // namespace snell::bench
