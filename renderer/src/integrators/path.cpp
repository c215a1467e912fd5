#include "integrators/path.h"

#include "core/sampling.h"

namespace snell {

// Russian roulette never keeps a path for sure: with albedo near 1 the
// expected path length is then bounded (1 / (1 - 0.95) = 20 bounces past rr_depth).
constexpr float kMaxSurvival = 0.95f;

PathTracer::PathTracer(std::shared_ptr<const Scene> scene, const v1::Integrator& config)
    : Renderer(std::move(scene)), config_(config) {
  const v1::PathParams& p = config_.pt();
  max_depth_ = p.max_depth();
  rr_depth_ = p.rr_depth();
  split_ = p.split();
  eta_scaling_ = p.eta_scaling();
}

void PathTracer::render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
                        const std::atomic<bool>* cancel) {
  Counters total;
  for_each_pixel_sample(
      spec, out, threads, cancel,
      [&](int x, int y, uint64_t index, Counters& c) { return sample_pixel(x, y, index, spec.seed, c); }, total);
  stats.set_camera_paths(stats.camera_paths() + total.camera_paths);
  stats.set_rays(stats.rays() + total.rays);
}

Rgb PathTracer::environment_hit(Vec3) const {
  const Rgb* env = scene_->lights().environment();
  return env ? *env : Rgb{};
}

Rgb PathTracer::sample_pixel(int x, int y, uint64_t index, uint64_t seed, Counters& counters) const {
  const Camera& camera = scene_->camera();
  Sampler sampler(seed, Stream::Camera, uint64_t(y) * uint64_t(camera.width()) + uint64_t(x), index);
  const Vec2f jitter = sampler.next_2d();
  ++counters.camera_paths;
  return trace_camera_chain(camera.generate(float(x) + jitter.x, float(y) + jitter.y), {Rgb(1), Rgb(1), 1}, split_,
                            0, index, sampler, counters);
}

// The camera's segment of the path: through specular surfaces up to the first
// diffuse or glossy hit, splitting at dielectrics. `slot` is the first of this
// branch's `budget` first-bounce rays among the sample's `split` rays.
Rgb PathTracer::trace_camera_chain(Ray ray, PathState state, uint32_t budget, uint32_t slot, uint64_t sample_index,
                                   Sampler& sampler, Counters& counters) const {
  Rgb radiance;
  for (;;) {
    // Find the next surface; the environment if there is none.
    ++counters.rays;
    SurfaceHit hit;
    if (!scene_->intersect(ray, &hit)) return radiance + state.beta * environment_hit(ray.d);

    // Emission seen directly or through specular surfaces counts in full.
    const Vec3 wo_world = -ray.d;
    radiance += state.beta * scene_->emitted(hit, wo_world);
    if (state.depth >= max_depth_) return radiance;

    const Material& material = scene_->material_of(hit);
    const ShadingPoint sp = shading_point(hit, wo_world);
    if (!material.is_specular())
      return radiance + split_at_first_bounce(hit, wo_world, state, budget, slot, sample_index, sampler, counters);

    // A specular surface: follow every branch, dividing the budget.
    SpecularBranch branches[2];
    const int n = material.specular_branches(sp.wo, branches);
    if (n == 0) return radiance;
    float shares[2] = {branches[0].fresnel_share, n == 2 ? branches[1].fresnel_share : 0.0f};
    BranchBudget budgets[2];
    divide_split_budget(budget, shares, n, sampler.next_1d(), budgets);
    // The last branch continues in this loop; the others recurse.
    int last = -1;
    for (int b = 0; b < n; ++b)
      if (budgets[b].rays > 0) last = b;
    if (last < 0) return radiance;
    uint32_t branch_slot = slot;
    for (int b = 0; b < n; ++b) {
      if (budgets[b].rays == 0) continue;
      const SpecularBranch& br = branches[b];
      const Vec3 wi_world = sp.frame.to_world(br.wi);
      const bool transmission = br.lobe & kTransmission;
      PathState next = state;
      next.beta = state.beta * br.weight * (budgets[b].weight_scale * eta_factor(br.eta_ratio));
      next.rr_beta = state.rr_beta * br.weight * budgets[b].weight_scale;
      next.depth = state.depth + 1;
      const Ray next_ray = spawn_ray(hit, wi_world);
      const bool valid = geometric_side_ok(hit, wo_world, wi_world, transmission);
      if (b != last) {
        if (valid) {
          Sampler branch_sampler = sampler;
          radiance += trace_camera_chain(next_ray, next, budgets[b].rays, branch_slot, sample_index, branch_sampler,
                                         counters);
        }
        branch_slot += budgets[b].rays;
        continue;
      }
      if (!valid) return radiance;
      ray = next_ray;
      state = next;
      budget = budgets[b].rays;
      slot = branch_slot;
    }
  }
}

// The first diffuse or glossy hit: `budget` independent continuations, each
// with its own light sample, averaged. Their sample indices are the sample's
// slots, so the split rays of one pixel sample are stratified together.
Rgb PathTracer::split_at_first_bounce(const SurfaceHit& hit, Vec3 wo, const PathState& state, uint32_t budget,
                                      uint32_t slot, uint64_t sample_index, const Sampler& sampler,
                                      Counters& counters) const {
  Rgb sum;
  for (uint32_t k = 0; k < budget; ++k) {
    Sampler sub = sampler.at_index(sample_index * split_ + slot + k);
    sum += trace_from_bounce(hit, wo, state, sub, counters);
  }
  return sum / float(budget);
}

// Ordinary path tracing from a diffuse or glossy hit on.
Rgb PathTracer::trace_from_bounce(SurfaceHit hit, Vec3 wo_world, PathState state, Sampler& sampler,
                                  Counters& counters) const {
  Rgb radiance;
  for (;;) {
    const Material& material = scene_->material_of(hit);
    const ShadingPoint sp = shading_point(hit, wo_world);

    // Light the vertex directly, unless the path is already as long as allowed.
    if (!material.is_specular() && state.depth < max_depth_)
      radiance += state.beta * estimate_direct(*scene_, hit, sp, material, sampler, counters, DirectWeight::Mis);
    if (state.depth >= max_depth_) return radiance;

    // Sample the next direction from the BSDF (a dielectric picks one branch).
    const auto d = sample_direction(material, hit, sp, wo_world, sampler);
    if (!d) return radiance;
    const BsdfSample* s = &d->bsdf;
    const Vec3 wi_world = d->wi;
    state.beta *= s->weight * eta_factor(s->eta_ratio);
    state.rr_beta *= s->weight;
    ++state.depth;

    // Trace it; count emission there, weighted by MIS against light sampling.
    const SurfaceHit prev = hit;
    const Vec3 side = sp.wo.z > 0 ? sp.frame.n : -sp.frame.n;
    ++counters.rays;
    if (!scene_->intersect(spawn_ray(prev, wi_world), &hit)) {
      const Rgb env = environment_hit(wi_world);
      if (!env.is_black()) {
        const float w = s->is_delta() ? 1.0f : power_heuristic(s->pdf, scene_->lights().pdf_environment(wi_world, side));
        radiance += state.beta * env * w;
      }
      return radiance;
    }
    wo_world = -wi_world;
    const Rgb emitted = scene_->emitted(hit, wo_world);
    if (!emitted.is_black()) {
      const float w = s->is_delta() ? 1.0f : power_heuristic(s->pdf, scene_->lights().pdf_area(*scene_, hit, prev.p));
      radiance += state.beta * emitted * w;
    }

    // Possibly end the path with Russian roulette, on the eta-free throughput.
    const float u_rr = sampler.next_1d();  // drawn every bounce, so dimensions stay aligned
    if (state.depth >= rr_depth_) {
      const float survive = std::min(kMaxSurvival, state.rr_beta.max());
      if (!(survive > 0) || u_rr >= survive) return radiance;
      state.beta *= 1.0f / survive;
      state.rr_beta *= 1.0f / survive;
    }
  }
}

}  // namespace snell
