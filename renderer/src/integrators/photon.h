// Progressive photon mapper ("pm"), in the probabilistic formulation of
// Knaus & Zwicker (2011): every pass traces a fresh photon map and renders an
// independent estimate with radius r_k; the image is the mean over passes.
//
// | parameter        | type  | default | meaning                                                  |
// |------------------|-------|---------|----------------------------------------------------------|
// | photons_per_pass | uint  | 100000  | photons emitted per pass                                 |
// | radius           | float | 0       | gather radius of pass 1; 0: 2% of the scene's bounding radius |
// | alpha            | float | 0.6667  | r_k^2 = r_1^2 * prod_{i<k} (i + alpha) / (i + 1)         |
// | max_depth        | uint  | 12      | longest photon path and longest camera path, in segments |
// | nee              | bool  | true    | direct light by next-event estimation instead of photons |
// | final_gather     | bool  | false   | one BSDF bounce before the photon lookup                 |
// | spp_per_pass     | uint  | 1       | camera samples per pixel in each pass                    |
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
#pragma once

#include <map>
#include <mutex>
#include <string>

#include <tbb/collaborative_call_once.h>

#include "integrators/common.h"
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
  bool biased() const override { return true; }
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

// Radiance toward sp.wo from the photons within `radius` of hit, with the
// Epanechnikov kernel 2 / (pi r^2) (1 - d^2 / r^2).
Rgb photon_density_estimate(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                            const PhotonMap& map, float radius);

// Photons count toward a point only when their surface faces within this
// cosine of the point's: photons on a perpendicular wall of a corner, or on
// the far side of a thin wall, are not light arriving at the point.
inline constexpr float kPhotonNormalCos = 0.8f;

}  // namespace snell
