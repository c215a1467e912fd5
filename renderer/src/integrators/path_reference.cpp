#include "integrators/path_reference.h"

#include "core/sampling.h"
#include "integrators/split.h"

namespace snell {

void ReferencePathTracer::render(const TileSpec& spec, TileBuffer& out, int threads, Counters& counters) const {
  for_each_pixel_sample(
      spec, out, threads, nullptr,
      [&](int x, int y, uint64_t index, Counters& c) { return sample_pixel(x, y, index, spec.seed, c); }, counters);
}

Rgb ReferencePathTracer::sample_pixel(int x, int y, uint64_t index, uint64_t seed, Counters& counters) const {
  const Camera& camera = scene_.camera();
  Sampler sampler = camera_sampler(seed, uint64_t(y) * uint64_t(camera.width()) + uint64_t(x), index);
  const Vec2f jitter = sampler.next_2d();
  ++counters.camera_paths;
  std::vector<Rgb> slots(settings_.split);
  trace_camera_chain(camera.generate(float(x) + jitter.x, float(y) + jitter.y), {Rgb(1), Rgb(1), 1}, settings_.split,
                     0, sampler, slots.data(), counters);
  // The sample's value: its slots in slot order.
  Rgb v = slots[0];
  for (uint32_t k = 1; k < settings_.split; ++k) v += slots[k];
  return v;
}

// The camera's segment of the path: through specular surfaces up to the first
// diffuse or glossy hit, splitting at dielectrics. `slot` is the first of this
// branch's `budget` first-bounce rays among the sample's `split` rays; the
// segment's radiance goes to that slot.
void ReferencePathTracer::trace_camera_chain(Ray ray, State state, uint32_t budget, uint32_t slot, Sampler& sampler,
                                             Rgb* slots, Counters& counters) const {
  Rgb radiance;
  for (;;) {
    // Find the next surface; the environment if there is none.
    ++counters.rays;
    SurfaceHit hit;
    if (!scene_.intersect(ray, &hit)) {
      const Rgb* env = scene_.lights().environment();
      if (env && !env->is_black()) radiance += state.beta * *env * 1.0f;
      slots[slot] += radiance;
      return;
    }

    // Emission seen directly or through specular surfaces counts in full.
    const Vec3 wo_world = -ray.d;
    radiance += state.beta * scene_.emitted(hit, wo_world);
    if (state.depth >= settings_.max_depth) {
      slots[slot] += radiance;
      return;
    }

    const Material& material = scene_.material_of(hit);
    const ShadingPoint sp = shading_point(hit, wo_world);
    if (!material.is_specular()) {
      // `budget` independent continuations, each with its own light sample,
      // 1 / budget of the throughput each; the first goes on adding to this
      // segment's radiance, as the batched loop's lane does.
      const uint64_t first_index = sampler.index() * settings_.split + slot;
      State each = state;
      each.beta = state.beta * (1.0f / float(budget));
      for (uint32_t k = 0; k < budget; ++k) {
        Sampler sub = sampler.at_index(first_index + k);
        slots[slot + k] += trace_from_bounce(hit, wo_world, each, sub, counters, k == 0 ? radiance : Rgb{});
      }
      return;
    }

    // A specular surface: follow every branch, dividing the budget.
    SpecularBranch branches[2];
    const int n = material.specular_branches(sp.wo, branches);
    if (n == 0) {
      slots[slot] += radiance;
      return;
    }
    const float shares[2] = {branches[0].fresnel_share, n == 2 ? branches[1].fresnel_share : 0.0f};
    BranchBudget budgets[2];
    divide_split_budget(budget, shares, n, sampler.next_1d(), budgets);
    slots[slot] += radiance;
    radiance = Rgb{};
    // The first branch traced continues in this loop, the other recurses.
    bool continuing = false;
    Ray next_ray;
    State next_state;
    uint32_t next_budget = 0, next_slot = 0;
    uint32_t branch_slot = slot;
    for (int b = 0; b < n; ++b) {
      const uint32_t rays = budgets[b].rays;
      if (rays == 0) continue;
      const SpecularBranch& br = branches[b];
      const Vec3 wi_world = sp.frame.to_world(br.wi);
      if (!geometric_side_ok(hit, wo_world, wi_world, br.lobe & kTransmission)) {
        branch_slot += rays;
        continue;
      }
      State next = state;
      next.beta = state.beta * br.weight * (budgets[b].weight_scale * eta_factor(br.eta_ratio));
      next.rr_beta = state.rr_beta * br.weight * budgets[b].weight_scale;
      next.depth = state.depth + 1;
      const Ray branch_ray = spawn_ray(hit, wi_world);
      if (!continuing) {
        continuing = true;
        next_ray = branch_ray;
        next_state = next;
        next_budget = rays;
        next_slot = branch_slot;
      } else {
        Sampler branch_sampler = sampler;
        trace_camera_chain(branch_ray, next, rays, branch_slot, branch_sampler, slots, counters);
      }
      branch_slot += rays;
    }
    if (!continuing) return;
    ray = next_ray;
    state = next_state;
    budget = next_budget;
    slot = next_slot;
  }
}

// Ordinary path tracing from a diffuse or glossy hit on.
Rgb ReferencePathTracer::trace_from_bounce(SurfaceHit hit, Vec3 wo_world, State state, Sampler& sampler,
                                           Counters& counters, Rgb radiance) const {
  for (;;) {
    const Material& material = scene_.material_of(hit);
    const ShadingPoint sp = shading_point(hit, wo_world);

    // Light the vertex directly, unless the path is already as long as allowed.
    if (!material.is_specular() && state.depth < settings_.max_depth) {
      Ray shadow;
      Rgb value;
      if (prepare_direct(scene_, hit, sp, material, sampler, DirectWeight::Mis, &shadow, &value)) {
        ++counters.rays;
        if (!scene_.occluded(shadow)) radiance += state.beta * value;
      }
    }
    if (state.depth >= settings_.max_depth) return radiance;

    // Sample the next direction from the BSDF (a dielectric picks one branch).
    const auto d = sample_direction(material, hit, sp, wo_world, sampler);
    if (!d) return radiance;
    const BsdfSample* s = &d->bsdf;
    const Vec3 wi_world = d->wi;
    state.beta = state.beta * (s->weight * eta_factor(s->eta_ratio));
    state.rr_beta = state.rr_beta * s->weight;
    ++state.depth;

    // Trace it; count emission there, weighted by MIS against light sampling.
    const SurfaceHit prev = hit;
    const Vec3 side = sp.wo.z > 0 ? sp.frame.n : -sp.frame.n;
    ++counters.rays;
    if (!scene_.intersect(spawn_ray(prev, wi_world), &hit)) {
      const Rgb* env = scene_.lights().environment();
      if (env && !env->is_black()) {
        const float w =
            s->is_delta() ? 1.0f : power_heuristic(s->pdf, scene_.lights().pdf_environment(wi_world, side));
        radiance += state.beta * *env * w;
      }
      return radiance;
    }
    wo_world = -wi_world;
    const Rgb emitted = scene_.emitted(hit, wo_world);
    if (!emitted.is_black()) {
      const float w = s->is_delta() ? 1.0f : power_heuristic(s->pdf, scene_.lights().pdf_area(scene_, hit, prev.p));
      radiance += state.beta * emitted * w;
    }

    // Possibly end the path with Russian roulette, on the eta-free throughput (roulette_throughput).
    const float u_rr = sampler.next_1d();  // drawn every bounce, so dimensions stay aligned
    if (state.depth >= settings_.rr_depth) {
      const float survive = std::min(kMaxSurvival, roulette_throughput(settings_, state.beta, state.rr_beta).max());
      if (!(survive > 0) || u_rr >= survive) return radiance;
      state.beta = state.beta * (1.0f / survive);
      state.rr_beta = state.rr_beta * (1.0f / survive);
    }
  }
}

}  // namespace snell
