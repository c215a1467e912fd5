// Progressive photon mapper ("pm"), in the probabilistic formulation of
// Knaus & Zwicker (2011): every pass traces a fresh photon map and renders an
// independent estimate with radius r_k; the image is the mean over passes.
//
// | parameter        | type  | default | meaning                                                  |
// |------------------|-------|---------|----------------------------------------------------------|
// | photons_per_pass | uint  | 100000  | photons emitted per pass                                 |
// | radius           | float | 0       | gather radius of pass 1; 0: 2% of the scene's bounding radius |
// | alpha            | float | 0.6667  | r_k^2 = r_1^2 * prod_{i<k} (i + alpha) / (i + 1)         |
// | max_depth        | uint  | 12      | longest path in segments, light to camera (as pt's)      |
// | nee              | bool  | true    | direct light by next-event estimation instead of photons |
// | final_gather     | bool  | false   | one BSDF bounce before the photon lookup                 |
// | spp_per_pass     | uint  | 1       | camera samples per pixel in each pass                    |
// | boundary_correction | bool | true   | kernel kept on its surface, renormalised at its edges    |
//
// The defaults live in scene.proto (PhotonParams); this table documents them.
//
// Photons carry flux and are traced with the adjoint BSDFs: no (eta_t/eta_i)^2
// factor at refraction (the density estimate accounts for the squeezing), and
// the adjoint shading-normal correction. Camera paths carry radiance through
// specular surfaces to the first diffuse or glossy hit, with the factor.
//
// Direct light by NEE (MIS-weighted with one BSDF sample) is the default: it
// is unbiased and sharp where photons blur shadow edges, and the BSDF sample
// keeps glossy surfaces from depending on light sampling alone. Photons then
// carry only light that bounced at least once, which includes every caustic.
//
// Bias: a photon counts only for a path of at most max_depth segments, light
// to camera, as in pt; only photons on the query's own surface count (normal
// and plane filters), and the kernel is kept on that surface and renormalised
// where its disc leaves it (photon_kernel.h). What remains is the kernel's
// blur, which shrinks with the radius, r_k^2 ~ k^(alpha - 1). At the final
// preset the worst 4x4 region of every example scene is within 1% of pt and
// the means within 0.1% (test_pm_bias: 0.50-0.86%; bench part pmbias, which
// also gives draft and preview: 0.22-1.00%); the kernel over its whole disc
// is 0.4-1.6% off in its worst region and up to -0.34% in the mean
// (underwater: the pool's rim and walls).
//
// The remedies of issue 13 and what was kept:
// - Normal filter (kept, kPhotonNormalCos): concave corners stop borrowing
//   the other wall's photons.
// - Restricting the kernel to its surface with boundary compensation (kept,
//   boundary_correction): free edges, walls and water lines read the
//   surface's own density up to the edge instead of up to 50% dark.
// - Plane filter (kept, kPhotonPlaneSlack): a surface close behind, facing
//   the same way, is not the query's (a panel in front of an emitter).
// - Adaptive per-pixel radii (SPPM / Knaus-Zwicker statistics): not built.
//   They make pass k's radius at a pixel depend on the photons its earlier
//   passes found, so a pass is no longer a function of (scene, seed, k): the
//   service renders passes on any worker, in any order, and merges their
//   sums, which per-pixel state carried from pass to pass would break. The
//   boundary bias they would adapt to is what the support removes.
// - Final gather (final_gather, off by default): it moves the lookup one
//   bounce away, where its blur matters less, at the cost of a BSDF ray and a
//   lookup more per camera path. With the filters and the support, the first
//   hit's own lookup is already within 1% at the final preset, so the default
//   does not pay that cost; a user whose scene has sharp caustics seen
//   directly may still turn it on.
//
// Convergence: the estimate stays consistent, bias -> 0 as passes -> inf.
// r_k -> 0 (r_k^2 ~ r_1^2 k^(alpha-1) / Gamma(1 + alpha)) while the photons
// found per lookup, ~ r_k^2 k summed over passes, grow as k^alpha (alpha > 0):
// Knaus and Zwicker's conditions. The filters pass every photon of the
// query's own surface (the plane filter is scale-free and exact on spheres;
// the normal filter passes the disc of a smooth surface once r is small
// against its radius of curvature), and the support is the whole disc except
// within r of an edge, a set whose area -> 0; at an edge the renormalised
// kernel is exact for straight edges, and its error elsewhere is of the
// order of r. test_photon: ScheduleConverges checks the schedule's rates.
#pragma once

#include <map>
#include <mutex>
#include <string>

#include <tbb/collaborative_call_once.h>

#include "integrators/common.h"
#include "integrators/photon_kernel.h"
#include "integrators/photon_map.h"

namespace snell {

class PhotonMapper final : public Renderer {
 public:
  PhotonMapper(std::shared_ptr<const Scene> scene, const v1::Integrator& config);
  ~PhotonMapper() override;  // takes its maps out of the store
  void render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
              const std::atomic<bool>* cancel) override;
  const v1::Integrator& config() const override { return config_; }
  bool passes_span_image() const override { return true; }
  void prepare(uint64_t seed, uint64_t first, uint32_t count, v1::RenderStats& stats,
               const std::atomic<bool>* cancel) override;
  std::vector<uint32_t> held_passes(uint64_t seed) const override;

  // The photon map of a pass: built once per (seed, pass) and kept in the
  // store, since a worker renders many tiles of one pass. Build time goes into
  // stats. Null when cancelled; throws OverBudget when the store has no room.
  std::shared_ptr<const PhotonMap> photon_map(uint64_t seed, uint32_t pass, v1::RenderStats& stats,
                                              const std::atomic<bool>* cancel = nullptr);
  // Gather radius of pass k (0-based).
  float radius(uint32_t pass) const;

 private:
  using PassKey = std::pair<uint64_t, uint32_t>;  // (seed, pass)
  // A map being built: threads that ask for it meanwhile join in building it.
  struct Building {
    tbb::collaborative_once_flag once;
    PhotonBuild result;
    std::shared_ptr<const PhotonMap> map;
  };
  std::string store_key(PassKey pass) const;
  void build_into(Building& building, PassKey pass, v1::RenderStats& stats, const std::atomic<bool>* cancel);
  std::shared_ptr<const PhotonMap> keep(const std::shared_ptr<Building>& building, PassKey pass);
  Rgb sample_pass(int x, int y, uint32_t pass, uint64_t seed, const PhotonMap& map, float radius,
                  Counters& counters) const;
  Rgb trace_camera(Ray ray, Sampler& sampler, const PhotonMap& map, float radius, Counters& counters) const;
  Rgb shade_first_hit(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material, Sampler& sampler,
                      const PhotonMap& map, float radius, uint32_t depth, Counters& counters) const;
  Rgb lookup(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material, Sampler& sampler,
             const PhotonMap& map, float radius, uint32_t depth, Counters& counters) const;
  struct ChainEnd {
    bool reached = false;  // a diffuse or glossy hit with room for another segment
    SurfaceHit hit;
    Vec3 wo;
    Rgb beta;
    uint32_t depth = 0;
  };
  // Weight of an emitter (null: the environment) met first, seen along dir.
  using FirstWeight = std::function<float(const SurfaceHit*, Vec3)>;
  ChainEnd walk_specular(Ray ray, Rgb beta, uint32_t depth, Sampler& sampler, Counters& counters,
                         const FirstWeight& first_weight, bool follow, Rgb& radiance) const;

  v1::Integrator config_;
  v1::PhotonParams p_;
  float radius_1_;
  const uint64_t id_;  // unique per process: store keys of a destroyed renderer are never reused
  mutable std::mutex mutex_;
  std::map<PassKey, std::shared_ptr<Building>> building_;    // guarded by mutex_
  std::map<PassKey, std::weak_ptr<const PhotonMap>> kept_;   // in the store, or until it evicts them; guarded
};

}  // namespace snell
