// Path tracer ("pt"): unidirectional, next-event estimation with MIS,
// splitting at the first diffuse or glossy bounce, Russian roulette deeper.
//
// | parameter   | type | default | meaning                                                      |
// |-------------|------|---------|--------------------------------------------------------------|
// | max_depth   | uint | 12      | longest path in segments (1: emitters only, 2: direct light) |
// | rr_depth    | uint | 8       | depth from which Russian roulette may end a path             |
// | split       | uint | 4       | rays at the first diffuse/glossy bounce, shared by branches  |
// | eta_scaling | bool | true    | scale radiance by (eta_t/eta_i)^2 at refraction              |
//
// The defaults live in scene.proto (PathParams); this table documents them.
//
// The camera path is followed through specular surfaces first. At a dielectric
// before the first diffuse or glossy bounce both branches are traced and the
// split budget is divided between them (split.h). Deeper dielectric hits pick
// one branch by Russian roulette on Fresnel.
//
// The path carries radiance, so at every refraction from medium a (the camera's
// side) into medium b its throughput is scaled by (eta_a / eta_b)^2 (Veach
// §5.2). Russian roulette looks at the throughput with that factor divided out,
// so crossing water does not change which paths survive.
#pragma once

#include "integrators/common.h"
#include "integrators/split.h"
#include "scene.pb.h"

namespace snell {

class PathTracer final : public Renderer {
 public:
  PathTracer(std::shared_ptr<const Scene> scene, const v1::Integrator& config);
  void render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
              const std::atomic<bool>* cancel) override;
  const v1::Integrator& config() const override { return config_; }

  // One camera sample of pixel (x, y): exposed for tests.
  Rgb sample_pixel(int x, int y, uint64_t index, uint64_t seed, Counters& counters) const;

 private:
  struct PathState {
    Rgb beta;     // throughput, radiance scaling included
    Rgb rr_beta;  // throughput without the eta^2 factors, for Russian roulette
    uint32_t depth;  // segments traced so far
  };
  Rgb trace_camera_chain(Ray ray, PathState state, uint32_t budget, uint32_t slot, uint64_t sample_index,
                         Sampler& sampler, Counters& counters) const;
  Rgb split_at_first_bounce(const SurfaceHit& hit, Vec3 wo, const PathState& state, uint32_t budget, uint32_t slot,
                            uint64_t sample_index, const Sampler& sampler, Counters& counters) const;
  Rgb trace_from_bounce(SurfaceHit hit, Vec3 wo, PathState state, Sampler& sampler, Counters& counters) const;
  Rgb environment_hit(Vec3 dir) const;
  float eta_factor(float eta_ratio) const { return eta_scaling_ ? eta_ratio * eta_ratio : 1.0f; }

  v1::Integrator config_;
  uint32_t max_depth_, rr_depth_, split_;
  bool eta_scaling_;
};

}  // namespace snell
