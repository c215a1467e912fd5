// The path tracer one path at a time: the straightforward loop that the
// batched one (path_batch.h) must agree with. Not registered as an
// integrator: tests and benchmarks use it as the reference.
//
// It is the same algorithm as PathBatch, written as recursion over the camera
// segment's branches, with scene.intersect / scene.occluded (rtcIntersect1 /
// rtcOccluded1) for every ray, and it sums a sample's radiance in the same
// slots, so where Embree reports the same primitives for single rays as for
// packets the two give the same bits.
#pragma once

#include <vector>

#include "integrators/common.h"
#include "integrators/path_batch.h"

namespace snell {

class ReferencePathTracer {
 public:
  ReferencePathTracer(const Scene& scene, const PathSettings& settings) : scene_(scene), settings_(settings) {}

  // One camera sample of pixel (x, y).
  Rgb sample_pixel(int x, int y, uint64_t index, uint64_t seed, Counters& counters) const;
  // Every pixel sample of spec into out, rows in parallel on `threads`.
  void render(const TileSpec& spec, TileBuffer& out, int threads, Counters& counters) const;

 private:
  struct State {
    Rgb beta;     // throughput, radiance scaling included
    Rgb rr_beta;  // throughput without the eta^2 factors, for Russian roulette
    uint32_t depth;  // segments traced so far
  };
  void trace_camera_chain(Ray ray, State state, uint32_t budget, uint32_t slot, Sampler& sampler, Rgb* slots,
                          Counters& counters) const;
  // Adds the path's radiance from a diffuse or glossy hit on to `radiance`.
  Rgb trace_from_bounce(SurfaceHit hit, Vec3 wo, State state, Sampler& sampler, Counters& counters,
                        Rgb radiance) const;
  float eta_factor(float eta_ratio) const { return settings_.eta_scaling ? eta_ratio * eta_ratio : 1.0f; }

  const Scene& scene_;
  PathSettings settings_;
};

}  // namespace snell
