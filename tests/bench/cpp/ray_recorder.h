// Rays distributed like the path tracer's, recorded for replay against the
// bare BVH. The recorder follows the path tracer's algorithm (camera chain
// through specular surfaces with the split budget shared at dielectrics, `split`
// continuations at the first diffuse or glossy hit, one NEE shadow ray and one
// BSDF ray per vertex, Russian roulette from rr_depth on) but computes no
// radiance, so the recorded mix of primary, bounce and shadow rays, their
// origins and directions, and their order match what the renderer traces.
#pragma once

#include <cstdint>
#include <vector>

#include "scene/scene.h"

namespace snell::bench {

struct RecordedRay {
  Vec3 o, d;
  float t_far;
};

struct RecordedRays {
  std::vector<RecordedRay> intersect;  // closest-hit rays, in path order
  std::vector<RecordedRay> occluded;   // shadow rays, in path order
  uint64_t primary = 0;                // of which camera rays
  uint64_t camera_paths = 0;
};

struct RecorderOptions {
  uint32_t max_depth = 12, rr_depth = 5, split = 4;
  uint32_t spp = 1;  // camera samples per pixel recorded
  uint64_t seed = 0;
  int pixel_stride = 1;  // record every n-th pixel of every row and column
};

RecordedRays record_rays(const Scene& scene, const RecorderOptions& options);

}  // namespace snell::bench
