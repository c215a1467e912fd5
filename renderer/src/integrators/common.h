// Pieces every integrator shares: the per-pixel driver over a tile, counters,
// shading frames and next-event estimation.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>

#include "core/math.h"
#include "core/parallel.h"
#include "core/sampler.h"
#include "materials/material.h"
#include "scene/scene.h"
#include "snell/render.h"

namespace snell {

// Work done by one thread; summed into RenderStats at the end of a render.
struct Counters {
  uint64_t camera_paths = 0;
  uint64_t rays = 0;
  uint64_t nonfinite = 0;  // samples replaced by zero at the film
  Counters& operator+=(const Counters& o) {
    camera_paths += o.camera_paths;
    rays += o.rays;
    nonfinite += o.nonfinite;
    return *this;
  }
};

// The shading frame at a hit, with wo in it. Falls back to the geometric normal
// where interpolated normals put wo on the other side, so a material never
// sees a side that disagrees with the geometry.
struct ShadingPoint {
  Frame frame;
  Vec3 wo;  // local
  bool front;  // wo on the geometric front side
};
inline ShadingPoint shading_point(const SurfaceHit& hit, Vec3 wo_world) {
  const bool front = dot(wo_world, hit.ng) > 0;
  const bool agree = (dot(wo_world, hit.ns) > 0) == front;
  const Frame frame(agree ? hit.ns : hit.ng);
  return {frame, frame.to_local(wo_world), front};
}
// Reflection must leave on wo's geometric side, refraction on the other side;
// otherwise shading normals would leak light through the surface.
inline bool geometric_side_ok(const SurfaceHit& hit, Vec3 wo_world, Vec3 wi_world, bool transmission) {
  const float a = dot(wo_world, hit.ng), b = dot(wi_world, hit.ng);
  return transmission ? a * b < 0 : a * b > 0;
}

// A BSDF sample as a world direction; empty when the material declines or the
// direction leaves on the wrong side of the geometry. Draws three dimensions.
struct DirectionSample {
  BsdfSample bsdf;
  Vec3 wi;  // world
};
std::optional<DirectionSample> sample_direction(const Material& material, const SurfaceHit& hit, const ShadingPoint& sp,
                                                Vec3 wo_world, Sampler& sampler);

// Direct light at a diffuse or glossy hit by one light sample. With `mis` it
// is weighted against BSDF sampling (power heuristic), and the caller must add
// the BSDF-sampled hits on emitters with the matching weight; without, it is
// the whole direct-light estimate.
enum class DirectWeight { Mis, Full };
Rgb estimate_direct(const Scene& scene, const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                    Sampler& sampler, Counters& counters, DirectWeight weighting);
// estimate_direct without its shadow ray's test, for callers that trace shadow
// rays in batches: false when there is no ray to trace (the estimate is 0);
// otherwise *shadow is the ray and *value the estimate if it is unblocked.
bool prepare_direct(const Scene& scene, const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                    Sampler& sampler, DirectWeight weighting, Ray* shadow, Rgb* value);

// Render `spec` pixel by pixel: for each pixel and sample unit call
// sample(x, y, index, counters) and add the value to out. Rows run in parallel
// on up to `threads` threads, with flush-to-zero set on each.
using PixelSampleFn = std::function<Rgb(int x, int y, uint64_t index, Counters& counters)>;
void for_each_pixel_sample(const TileSpec& spec, TileBuffer& out, int threads, const std::atomic<bool>* cancel,
                           const PixelSampleFn& sample, Counters& total);

}  // namespace snell
