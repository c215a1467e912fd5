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
//
// Paths are traced in batches, a bounce at a time (path_batch.h); the same
// algorithm one path at a time is path_reference.h, which tests compare with.
#pragma once

#include <memory>

#include "integrators/common.h"
#include "integrators/path_batch.h"
#include "scene.pb.h"

namespace snell {

class PathTracer final : public Renderer {
 public:
  PathTracer(std::shared_ptr<const Scene> scene, const v1::Integrator& config, const BatchOptions& batch = {});
  ~PathTracer() override;
  void render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
              const std::atomic<bool>* cancel) override;
  const v1::Integrator& config() const override { return config_; }
  const PathSettings& settings() const { return settings_; }

 private:
  struct Batches;
  v1::Integrator config_;
  PathSettings settings_;
  BatchOptions batch_;
  KernelScene kernel_scene_;
  std::unique_ptr<Batches> batches_;  // one per thread, made on first use
};

// The settings a validated Integrator config asks for.
PathSettings path_settings(const v1::Integrator& config);

}  // namespace snell
