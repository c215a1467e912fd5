#include "integrators/photon.h"

#include <chrono>
#include <cmath>
#include <cstdio>

#include "core/sampling.h"

namespace snell {
namespace {

// Without a store of the host's, a renderer keeps the maps of the last few
// passes: the CLI renders a pass's tiles together, and the previous pass's
// stragglers may still need theirs.
constexpr size_t kRecentMaps = 3;

class RecentMaps final : public SharedStore {
 public:
  std::shared_ptr<const void> find(const std::string& key) override {
    std::lock_guard lock(mutex_);
    for (const auto& [k, v] : entries_)
      if (k == key) return v;
    return nullptr;
  }
  void put(const std::string& key, std::shared_ptr<const void> value, uint64_t) override {
    std::shared_ptr<const void> evicted;  // destroyed after the lock is released
    std::lock_guard lock(mutex_);
    entries_.emplace_back(key, std::move(value));
    if (entries_.size() > kRecentMaps) {
      evicted = std::move(entries_.front().second);
      entries_.erase(entries_.begin());
    }
  }
  void erase(const std::string& key) override {
    std::lock_guard lock(mutex_);
    std::erase_if(entries_, [&](const auto& e) { return e.first == key; });
  }
  uint64_t room() const override { return UINT64_MAX; }
  uint64_t capacity() const override { return UINT64_MAX; }

 private:
  std::mutex mutex_;
  std::vector<std::pair<std::string, std::shared_ptr<const void>>> entries_;
};

std::atomic<uint64_t> next_renderer_id{1};

double seconds_since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}

std::string megabytes(uint64_t bytes) {
  char out[32];
  std::snprintf(out, sizeof out, "%.1f MB", double(bytes) / 1e6);
  return out;
}

}  // namespace

PhotonMapper::PhotonMapper(std::shared_ptr<const Scene> scene, const v1::Integrator& config)
    : Renderer(std::move(scene)), config_(config), p_(config.pm()), id_(next_renderer_id++) {
  radius_1_ = p_.radius() > 0 ? p_.radius() : 0.02f * scene_->radius();
  use_store(std::make_shared<RecentMaps>());  // Renderer::create swaps in the host's store, if any
}

PhotonMapper::~PhotonMapper() {
  for (const auto& [pass, map] : kept_) store()->erase(store_key(pass));
}

float PhotonMapper::radius(uint32_t pass) const {
  // prod_{i=1}^{k-1} (i + alpha) / (i + 1) = Gamma(k + alpha) Gamma(2) / (Gamma(1 + alpha) Gamma(k + 1)).
  const double k = double(pass) + 1.0, a = p_.alpha();
  const double log_ratio = std::lgamma(k + a) - std::lgamma(1.0 + a) - std::lgamma(k + 1.0);
  return float(double(radius_1_) * std::sqrt(std::exp(log_ratio)));
}

std::string PhotonMapper::store_key(PassKey pass) const {
  return "photon-map/" + std::to_string(id_) + "/" + std::to_string(pass.first) + "/" + std::to_string(pass.second);
}

std::shared_ptr<const PhotonMap> PhotonMapper::photon_map(uint64_t seed, uint32_t pass, v1::RenderStats& stats,
                                                          const std::atomic<bool>* cancel) {
  const PassKey key{seed, pass};
  std::shared_ptr<const PhotonMap> kept;
  std::shared_ptr<Building> building;
  {
    std::lock_guard lock(mutex_);
    auto it = kept_.find(key);
    if (it != kept_.end()) kept = it->second.lock();
    if (!kept) {
      auto& slot = building_[key];
      if (!slot) slot = std::make_shared<Building>();
      building = slot;
    }
  }
  if (kept) {
    store()->find(store_key(key));  // a use, for the store's eviction order
  } else {
    // Threads that ask for a map being built join in building it.
    tbb::collaborative_call_once(building->once, [&] { build_into(*building, key, stats, cancel); });
    kept = keep(building, key);
  }
  if (kept) stats.set_photon_map_bytes(std::max<uint64_t>(stats.photon_map_bytes(), kept->bytes()));
  return kept;
}

void PhotonMapper::build_into(Building& building, PassKey pass, v1::RenderStats& stats,
                              const std::atomic<bool>* cancel) {
  const auto start = std::chrono::steady_clock::now();
  PhotonTraceOptions o;
  o.seed = pass.first;
  o.pass = pass.second;
  o.photons = p_.photons_per_pass();
  o.max_depth = p_.max_depth();
  o.store_direct = !p_.nee() || p_.final_gather();
  // The map must fit in what the store can free: stop tracing before it outgrows that.
  building.result = PhotonMap::build(*scene_, o, {cancel, store()->room()});
  if (building.result.status != PhotonBuild::Status::Built) return;
  building.map = std::move(building.result.map);
  stats.set_photon_build_seconds(stats.photon_build_seconds() + seconds_since(start));
  stats.set_photons_emitted(stats.photons_emitted() + building.map->emitted());
  stats.set_photons_stored(stats.photons_stored() + building.map->photons().size());
  stats.set_photon_maps_built(stats.photon_maps_built() + 1);
  stats.set_rays(stats.rays() + building.map->rays());
}

std::shared_ptr<const PhotonMap> PhotonMapper::keep(const std::shared_ptr<Building>& building, PassKey pass) {
  bool first = false;
  {
    std::lock_guard lock(mutex_);
    auto it = building_.find(pass);
    if (it != building_.end() && it->second == building) {
      building_.erase(it);
      first = true;
      if (building->map) {
        std::erase_if(kept_, [](const auto& e) { return e.second.expired(); });
        kept_[pass] = building->map;
      }
    }
  }
  const PhotonBuild& result = building->result;
  if (result.status == PhotonBuild::Status::OverBudget)
    throw OverBudget("params.photons_per_pass",
                     "the photon map of pass " + std::to_string(pass.second) + " would take about " +
                         megabytes(result.bytes) + ", beyond the " + megabytes(store()->room()) +
                         " the memory budget (" + megabytes(store()->capacity()) + ") has room for",
                     result.bytes, store()->capacity());
  if (!building->map) return nullptr;  // cancelled
  if (first) {
    try {
      store()->put(store_key(pass), building->map, building->map->bytes());
    } catch (const OverBudget& e) {
      throw OverBudget("params.photons_per_pass", "the photon map of pass " + std::to_string(pass.second) + ": " +
                                                      e.message(), e.needed(), e.capacity());
    }
  }
  return building->map;
}

std::vector<uint32_t> PhotonMapper::held_passes(uint64_t seed) const {
  std::vector<uint32_t> passes;
  std::lock_guard lock(mutex_);
  for (const auto& [key, map] : kept_)
    if (key.first == seed && !map.expired()) passes.push_back(key.second);
  return passes;  // ascending: kept_ is ordered by (seed, pass)
}

void PhotonMapper::prepare(uint64_t seed, uint64_t first, uint32_t count, v1::RenderStats& stats,
                           const std::atomic<bool>* cancel) {
  for (uint64_t pass = first; pass < first + count; ++pass) {
    if (cancel && cancel->load()) return;
    photon_map(seed, uint32_t(pass), stats, cancel);
  }
}

void PhotonMapper::render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads,
                          const std::atomic<bool>* cancel) {
  for (uint64_t pass = spec.first; pass < spec.first + spec.count; ++pass) {
    if (cancel && cancel->load()) return;
    std::shared_ptr<const PhotonMap> map;
    run_in_arena(threads, [&] { map = photon_map(spec.seed, uint32_t(pass), stats, cancel); });
    if (!map) return;  // cancelled while it was built
    const float r = radius(uint32_t(pass));
    const auto start = std::chrono::steady_clock::now();
    Counters total;
    const TileSpec one{spec.rect, pass, 1, spec.seed};
    for_each_pixel_sample(
        one, out, threads, cancel,
        [&](int x, int y, uint64_t, Counters& c) { return sample_pass(x, y, uint32_t(pass), spec.seed, *map, r, c); },
        total);
    stats.set_gather_seconds(stats.gather_seconds() + seconds_since(start));
    stats.set_camera_paths(stats.camera_paths() + total.camera_paths);
    stats.set_rays(stats.rays() + total.rays);
  }
}

// One pass's estimate of a pixel: the mean of spp_per_pass camera paths.
Rgb PhotonMapper::sample_pass(int x, int y, uint32_t pass, uint64_t seed, const PhotonMap& map, float radius,
                              Counters& counters) const {
  const Camera& camera = scene_->camera();
  const uint64_t pixel = uint64_t(y) * uint64_t(camera.width()) + uint64_t(x);
  const uint32_t spp = p_.spp_per_pass();
  Rgb sum;
  for (uint32_t j = 0; j < spp; ++j) {
    // A pass is one sample unit of the pixel, so it belongs to replica pass mod
    // kReplicas (TileBuffer); its camera paths must draw from that replica's
    // scramble, or replicas would share one and their spread would lie.
    Sampler sampler = replica_sampler(seed, pixel, replica_of(pass), uint64_t(pass / kReplicas) * spp + j);
    const Vec2f jitter = sampler.next_2d();
    ++counters.camera_paths;
    sum += trace_camera(camera.generate(float(x) + jitter.x, float(y) + jitter.y), sampler, map, radius, counters);
  }
  return sum / float(spp);
}

// The camera path: radiance through specular surfaces to the first diffuse or
// glossy hit, where photons (and NEE) take over.
Rgb PhotonMapper::trace_camera(Ray ray, Sampler& sampler, const PhotonMap& map, float radius,
                               Counters& counters) const {
  Rgb radiance;
  const auto full = [](const SurfaceHit*, Vec3) { return 1.0f; };
  const ChainEnd end = walk_specular(ray, Rgb(1), 1, sampler, counters, full, true, radiance);
  if (!end.reached) return radiance;
  const ShadingPoint sp = shading_point(end.hit, end.wo);
  return radiance +
         end.beta * shade_first_hit(end.hit, sp, scene_->material_of(end.hit), sampler, map, radius, end.depth, counters);
}

// Follow a ray through specular surfaces, one branch each by Russian roulette
// on Fresnel and with the eta^2 factor of radiance, to the first diffuse or
// glossy hit with room left for another segment. Emitters and the environment
// met on the way are added to `radiance`; the first one weighted by
// first_weight (the MIS weight of a BSDF sample). With follow false the walk
// stops after the first hit.
PhotonMapper::ChainEnd PhotonMapper::walk_specular(Ray ray, Rgb beta, uint32_t depth, Sampler& sampler,
                                                   Counters& counters, const FirstWeight& first_weight, bool follow,
                                                   Rgb& radiance) const {
  for (bool first = true;; first = false, ++depth) {
    // Find the next surface; the environment if there is none.
    ++counters.rays;
    SurfaceHit hit;
    if (!scene_->intersect(ray, &hit)) {
      if (const Rgb* env = scene_->lights().environment())
        radiance += beta * *env * (first ? first_weight(nullptr, ray.d) : 1.0f);
      return {};
    }
    // Emitters seen directly or through specular surfaces.
    const Vec3 wo = -ray.d;
    const Rgb emitted = scene_->emitted(hit, wo);
    if (!emitted.is_black()) radiance += beta * emitted * (first ? first_weight(&hit, ray.d) : 1.0f);
    if (!follow || depth >= p_.max_depth()) return {};
    const Material& material = scene_->material_of(hit);
    if (!material.is_specular()) return {true, hit, wo, beta, depth};

    // A specular surface: one branch; the path carries radiance, so refraction scales it.
    const ShadingPoint sp = shading_point(hit, wo);
    const auto d = sample_direction(material, hit, sp, wo, sampler);
    if (!d) return {};
    beta *= d->bsdf.weight * (d->bsdf.eta_ratio * d->bsdf.eta_ratio);
    ray = spawn_ray(hit, d->wi);
  }
}

// Light leaving the first diffuse or glossy hit toward the camera. The
// light paths are split four ways, each counted once:
// - straight from a light: NEE and one BSDF sample, MIS-weighted (nee), or
//   the photons / the BSDF sample alone (no nee);
// - through specular surfaces from a light: the photons here, or with final
//   gather the BSDF sample's specular chain hitting an emitter;
// - after another diffuse or glossy bounce: the photons here, or with final
//   gather the photons at the BSDF sample's next diffuse or glossy hit.
Rgb PhotonMapper::shade_first_hit(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                                  Sampler& sampler, const PhotonMap& map, float radius, uint32_t depth,
                                  Counters& counters) const {
  const bool nee = p_.nee(), gather = p_.final_gather();
  Rgb radiance;
  if (nee) radiance += estimate_direct(*scene_, hit, sp, material, sampler, counters, DirectWeight::Mis);
  if (!gather) radiance += lookup(hit, sp, material, sampler, map, radius, depth, counters);
  if (!nee && !gather) return radiance;

  // One BSDF sample: the MIS partner of the light sample, and the gather ray.
  const auto d = sample_direction(material, hit, sp, sp.frame.to_world(sp.wo), sampler);
  if (!d) return radiance;
  const Vec3 side = sp.wo.z > 0 ? sp.frame.n : -sp.frame.n;
  const float pdf = d->bsdf.pdf;
  const auto mis = [&](const SurfaceHit* emitter, Vec3 dir) {
    if (!nee) return 1.0f;
    const LightSet& lights = scene_->lights();
    return power_heuristic(pdf, emitter ? lights.pdf_area(*scene_, *emitter, hit.p) : lights.pdf_environment(dir, side));
  };
  const ChainEnd end = walk_specular(spawn_ray(hit, d->wi), d->bsdf.weight, depth + 1, sampler, counters, mis, gather,
                                     radiance);
  if (!end.reached) return radiance;
  const ShadingPoint next = shading_point(end.hit, end.wo);
  return radiance + end.beta * lookup(end.hit, next, scene_->material_of(end.hit), sampler, map, radius, end.depth,
                                      counters);
}

// The photons' estimate at a camera path's vertex `depth` segments from the
// camera. Photons count only for paths the path tracer would also take: of
// at most max_depth segments, light to camera (otherwise pm keeps light that
// pt's truncation drops, 0.8% of an open pool of bright tiles at max_depth 12).
Rgb PhotonMapper::lookup(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material, Sampler& sampler,
                         const PhotonMap& map, float radius, uint32_t depth, Counters& counters) const {
  GatherOptions o;
  o.max_photon_depth = p_.max_depth() > depth ? p_.max_depth() - depth : 0;
  if (p_.boundary_correction()) {
    o.support = scene_.get();
    o.rotation = sampler.next_1d();
  }
  return photon_density_estimate(hit, sp, material, map, radius, o, &counters);
}

}  // namespace snell
