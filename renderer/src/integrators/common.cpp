#include "integrators/common.h"

#include <mutex>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/sampling.h"

namespace snell {

std::optional<DirectionSample> sample_direction(const Material& material, const SurfaceHit& hit, const ShadingPoint& sp,
                                                Vec3 wo_world, Sampler& sampler) {
  const float u_lobe = sampler.next_1d();
  const Vec2f u = sampler.next_2d();
  const auto s = material.sample(sp.wo, u_lobe, u);
  if (!s) return std::nullopt;
  const Vec3 wi = sp.frame.to_world(s->wi);
  if (!geometric_side_ok(hit, wo_world, wi, s->lobe & kTransmission)) return std::nullopt;
  return DirectionSample{*s, wi};
}

bool prepare_direct(const Scene& scene, const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                    Sampler& sampler, DirectWeight weighting, Ray* shadow, Rgb* value) {
  const float u_select = sampler.next_1d();
  const Vec2f u = sampler.next_2d();
  const Vec3 wo_world = sp.frame.to_world(sp.wo);
  const Vec3 side = sp.wo.z > 0 ? sp.frame.n : -sp.frame.n;
  const auto light = scene.lights().sample(scene, hit, side, u_select, u);
  if (!light || light->radiance.is_black() || !(light->pdf > 0)) return false;
  if (!geometric_side_ok(hit, wo_world, light->wi, false)) return false;
  const Vec3 wi = sp.frame.to_local(light->wi);
  const Rgb f = material.eval(sp.wo, wi) * abs_cos_theta(wi);
  if (f.is_black()) return false;
  *shadow = light->infinite ? spawn_ray(hit, light->wi) : spawn_shadow_ray(hit, light->p);
  const bool mis = weighting == DirectWeight::Mis && !light->delta;
  const float weight = mis ? power_heuristic(light->pdf, material.pdf(sp.wo, wi)) : 1.0f;
  *value = f * light->radiance * (weight / light->pdf);
  return true;
}

Rgb estimate_direct(const Scene& scene, const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                    Sampler& sampler, Counters& counters, DirectWeight weighting) {
  Ray shadow;
  Rgb value;
  if (!prepare_direct(scene, hit, sp, material, sampler, weighting, &shadow, &value)) return {};
  ++counters.rays;
  return scene.occluded(shadow) ? Rgb{} : value;
}

void for_each_pixel_sample(const TileSpec& spec, TileBuffer& out, int threads, const std::atomic<bool>* cancel,
                           const PixelSampleFn& sample, Counters& total) {
  std::mutex merge;
  auto rows = [&](const tbb::blocked_range<int>& range) {
    ScopedFlushDenormals ftz;
    Counters local;
    uint64_t nonfinite = 0;
    for (int y = range.begin(); y != range.end(); ++y) {
      if (cancel && cancel->load(std::memory_order_relaxed)) break;
      for (int x = spec.rect.x; x < spec.rect.x + spec.rect.width; ++x)
        for (uint64_t i = spec.first; i < spec.first + spec.count; ++i) {
          Rgb v = sample(x, y, i, local);
          // Guarded here, not in TileBuffer::add, because rows share the buffer's counter.
          if (!v.is_finite()) {
            ++nonfinite;
            v = Rgb{};
          }
          out.add(x, y, i, v.r, v.g, v.b);
        }
    }
    local.nonfinite += nonfinite;
    std::lock_guard lock(merge);
    total += local;
    out.count_nonfinite(nonfinite);
  };
  const tbb::blocked_range<int> all(spec.rect.y, spec.rect.y + spec.rect.height, 1);
  if (threads == 1) rows(all);
  else run_in_arena(threads, [&] { tbb::parallel_for(all, rows); });
}

}  // namespace snell
