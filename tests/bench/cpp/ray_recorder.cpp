#include "ray_recorder.h"

#include "integrators/common.h"
#include "integrators/split.h"

namespace snell::bench {
namespace {

class Recorder {
 public:
  Recorder(const Scene& scene, const RecorderOptions& o, RecordedRays& out) : scene_(scene), o_(o), out_(out) {}

  void pixel_sample(int x, int y, uint64_t index) {
    const Camera& camera = scene_.camera();
    Sampler sampler(o_.seed, Stream::Camera, uint64_t(y) * uint64_t(camera.width()) + uint64_t(x), index);
    const Vec2f jitter = sampler.next_2d();
    ++out_.camera_paths;
    ++out_.primary;
    camera_chain(camera.generate(float(x) + jitter.x, float(y) + jitter.y), 1, o_.split, sampler);
  }

 private:
  bool trace(const Ray& ray, SurfaceHit* hit) {
    out_.intersect.push_back({ray.o, ray.d, ray.t_far});
    return scene_.intersect(ray, hit);
  }

  // Through specular surfaces to the first diffuse or glossy hit, both branches
  // of a dielectric, the budget divided as the path tracer divides it.
  void camera_chain(Ray ray, uint32_t depth, uint32_t budget, Sampler& sampler) {
    for (;;) {
      SurfaceHit hit;
      if (!trace(ray, &hit) || depth >= o_.max_depth) return;
      const Vec3 wo = -ray.d;
      const Material& material = scene_.material_of(hit);
      const ShadingPoint sp = shading_point(hit, wo);
      if (!material.is_specular()) {
        for (uint32_t k = 0; k < budget; ++k) {
          Sampler sub = sampler.at_index(sampler.index() * o_.split + k);
          from_bounce(hit, wo, depth, sub);
        }
        return;
      }
      SpecularBranch branches[2];
      const int n = material.specular_branches(sp.wo, branches);
      if (n == 0) return;
      float shares[2] = {branches[0].fresnel_share, n == 2 ? branches[1].fresnel_share : 0.0f};
      BranchBudget budgets[2];
      divide_split_budget(budget, shares, n, sampler.next_1d(), budgets);
      int last = -1;
      for (int b = 0; b < n; ++b)
        if (budgets[b].rays > 0) last = b;
      if (last < 0) return;
      for (int b = 0; b < n; ++b) {
        if (budgets[b].rays == 0) continue;
        const Vec3 wi = sp.frame.to_world(branches[b].wi);
        const bool valid = geometric_side_ok(hit, wo, wi, branches[b].lobe & kTransmission);
        if (b != last) {
          if (valid) {
            Sampler branch = sampler;
            camera_chain(spawn_ray(hit, wi), depth + 1, budgets[b].rays, branch);
          }
          continue;
        }
        if (!valid) return;
        ray = spawn_ray(hit, wi);
        budget = budgets[b].rays;
        ++depth;
      }
    }
  }

  // Ordinary path tracing from a diffuse or glossy hit: NEE and a BSDF ray per vertex.
  void from_bounce(SurfaceHit hit, Vec3 wo, uint32_t depth, Sampler& sampler) {
    Rgb rr_beta(1);
    for (;;) {
      const Material& material = scene_.material_of(hit);
      const ShadingPoint sp = shading_point(hit, wo);
      if (!material.is_specular() && depth < o_.max_depth) shadow_ray(hit, sp, material, sampler);
      if (depth >= o_.max_depth) return;
      const float u_lobe = sampler.next_1d();
      const Vec2f u = sampler.next_2d();
      const auto s = material.sample(sp.wo, u_lobe, u);
      if (!s) return;
      const Vec3 wi = sp.frame.to_world(s->wi);
      if (!geometric_side_ok(hit, wo, wi, s->lobe & kTransmission)) return;
      rr_beta *= s->weight;
      ++depth;
      const SurfaceHit prev = hit;
      if (!trace(spawn_ray(prev, wi), &hit)) return;
      wo = -wi;
      const float u_rr = sampler.next_1d();
      if (depth >= o_.rr_depth) {
        const float survive = std::min(0.95f, rr_beta.max());
        if (!(survive > 0) || u_rr >= survive) return;
        rr_beta *= 1.0f / survive;
      }
    }
  }

  void shadow_ray(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material, Sampler& sampler) {
    const float u_select = sampler.next_1d();
    const Vec2f u = sampler.next_2d();
    const Vec3 wo = sp.frame.to_world(sp.wo);
    const Vec3 side = sp.wo.z > 0 ? sp.frame.n : -sp.frame.n;
    const auto light = scene_.lights().sample(scene_, hit, side, u_select, u);
    if (!light || light->radiance.is_black() || !(light->pdf > 0)) return;
    if (!geometric_side_ok(hit, wo, light->wi, false)) return;
    const Vec3 wi = sp.frame.to_local(light->wi);
    if ((material.eval(sp.wo, wi) * abs_cos_theta(wi)).is_black()) return;
    const Ray r = light->infinite ? spawn_ray(hit, light->wi) : spawn_shadow_ray(hit, light->p);
    out_.occluded.push_back({r.o, r.d, r.t_far});
  }

  const Scene& scene_;
  const RecorderOptions& o_;
  RecordedRays& out_;
};

}  // namespace

RecordedRays record_rays(const Scene& scene, const RecorderOptions& options) {
  RecordedRays out;
  Recorder recorder(scene, options, out);
  const int w = scene.camera().width(), h = scene.camera().height();
  ScopedFlushDenormals ftz;
  for (int y = 0; y < h; y += options.pixel_stride)
    for (int x = 0; x < w; x += options.pixel_stride)
      for (uint64_t i = 0; i < options.spp; ++i) recorder.pixel_sample(x, y, i);
  return out;
}

}  // namespace snell::bench
