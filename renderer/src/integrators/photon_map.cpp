#include "integrators/photon_map.h"

#include <nanoflann.hpp>

#include <tbb/parallel_for.h>

#include "integrators/common.h"

namespace snell {
namespace {

// nanoflann reads photon positions through this adaptor.
struct PhotonCloud {
  const std::vector<Photon>* photons;
  size_t kdtree_get_point_count() const { return photons->size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return (*photons)[i].p[int(dim)]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, PhotonCloud>, PhotonCloud, 3,
                                                 uint32_t>;

// A result set that hands each match to a callback instead of storing it.
struct CallbackResults {
  float radius_sq;
  const std::vector<Photon>* photons;
  void (*callback)(void*, const Photon&, float);
  void* context;
  size_t count = 0;
  size_t size() const { return count; }
  bool full() const { return true; }
  float worstDist() const { return radius_sq; }
  bool addPoint(float dist_sq, uint32_t index) {
    if (dist_sq < radius_sq) {
      callback(context, (*photons)[index], dist_sq);
      ++count;
    }
    return true;
  }
};

// Adjoint transport with shading normals (Veach §5.3): the flux factor
// |wo.ns| |wi.ng| / (|wo.ng| |wi.ns|), where wo points back toward the light.
float adjoint_shading_correction(const SurfaceHit& hit, Vec3 wo, Vec3 wi) {
  const float denominator = abs_dot(wo, hit.ng) * abs_dot(wi, hit.ns);
  if (!(denominator > 0)) return 0;
  return abs_dot(wo, hit.ns) * abs_dot(wi, hit.ng) / denominator;
}

constexpr uint64_t kChunk = 4096;  // photons per parallel chunk; fixes the concatenation order

}  // namespace

struct PhotonMap::Index {
  PhotonCloud cloud;
  Tree tree;
  explicit Index(const std::vector<Photon>* photons)
      : cloud{photons}, tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {}
};

PhotonMap::~PhotonMap() = default;

void trace_photon(const Scene& scene, const PhotonTraceOptions& o, uint64_t index, std::vector<Photon>& out,
                  uint64_t& rays) {
  Sampler sampler(o.seed, Stream::Photon, o.pass, index);
  const auto emission = scene.lights().emit(scene, sampler);
  if (!emission) return;
  Ray ray = emission->ray;
  Rgb flux = emission->flux;
  for (uint32_t depth = 1, bounces = 0;; ++depth, ++bounces) {
    // Find where the photon lands.
    ++rays;
    SurfaceHit hit;
    if (!scene.intersect(ray, &hit)) return;
    const Vec3 wo = -ray.d;
    const Material& material = scene.material_of(hit);
    const ShadingPoint sp = shading_point(hit, wo);

    // Store it on diffuse and glossy surfaces; direct photons only when asked.
    if (!material.is_specular() && (bounces > 0 || o.store_direct))
      out.push_back({hit.p, wo, sp.front ? hit.ng : -hit.ng, flux});
    if (depth >= o.max_depth) return;

    // Scatter with the adjoint BSDF: no eta^2 factor, shading-normal correction.
    const auto d = sample_direction(material, hit, sp, wo, sampler);
    const float u_rr = sampler.next_1d();
    if (!d) return;
    const Vec3 wi = d->wi;
    const Rgb weight = d->bsdf.weight * adjoint_shading_correction(hit, wo, wi);

    // Russian roulette on the scattering weight keeps photon powers even.
    const float survive = std::min(1.0f, weight.max());
    if (!(survive > 0) || u_rr >= survive) return;
    flux *= weight / survive;
    ray = spawn_ray(hit, wi);
  }
}

std::unique_ptr<PhotonMap> PhotonMap::build(const Scene& scene, const PhotonTraceOptions& o) {
  return std::move(build(scene, o, {}).map);
}

PhotonBuild PhotonMap::build(const Scene& scene, const PhotonTraceOptions& o, const PhotonBuildLimits& limits) {
  const uint64_t chunks = (uint64_t(o.photons) + kChunk - 1) / kChunk;
  std::vector<std::vector<Photon>> parts(chunks);
  std::vector<uint64_t> rays(chunks, 0);
  // Chunks stop starting once the build is cancelled or over budget; the
  // overshoot is at most the chunks in flight, one per thread.
  std::atomic<uint64_t> stored{0}, traced{0};
  std::atomic<bool> over{false};
  const auto stopped = [&] { return over.load() || (limits.cancel && limits.cancel->load()); };
  tbb::parallel_for(uint64_t(0), chunks, [&](uint64_t c) {
    if (stopped()) return;
    ScopedFlushDenormals ftz;
    const uint64_t end = std::min<uint64_t>(o.photons, (c + 1) * kChunk);
    for (uint64_t i = c * kChunk; i < end; ++i) trace_photon(scene, o, i, parts[c], rays[c]);
    traced += end - c * kChunk;
    const uint64_t total = stored += parts[c].size();
    if (max_bytes(total) > limits.max_bytes) over = true;
  });
  PhotonBuild out;
  if (over) {
    // Photons are independent, so the share stored so far extrapolates to the whole map.
    out.status = PhotonBuild::Status::OverBudget;
    out.bytes = max_bytes(uint64_t(double(stored) * double(o.photons) / double(std::max<uint64_t>(traced, 1))));
    return out;
  }
  if (limits.cancel && limits.cancel->load()) {
    out.status = PhotonBuild::Status::Cancelled;
    return out;
  }
  std::unique_ptr<PhotonMap> map(new PhotonMap());
  map->photons_.reserve(stored);
  for (auto& p : parts) {
    map->photons_.insert(map->photons_.end(), p.begin(), p.end());
    std::vector<Photon>().swap(p);  // free as we go: the peak stays near one copy
  }
  for (uint64_t r : rays) map->rays_ += r;
  map->emitted_ = o.photons;
  map->index_ = std::make_unique<Index>(&map->photons_);
  out.bytes = map->bytes();
  out.map = std::move(map);
  return out;
}

std::unique_ptr<PhotonMap> PhotonMap::from_photons(std::vector<Photon> photons, uint64_t emitted) {
  std::unique_ptr<PhotonMap> map(new PhotonMap());
  map->photons_ = std::move(photons);
  map->emitted_ = emitted;
  map->index_ = std::make_unique<Index>(&map->photons_);
  return map;
}

void PhotonMap::visit(Vec3 p, float radius, void (*callback)(void*, const Photon&, float), void* context) const {
  if (photons_.empty()) return;
  CallbackResults results{radius * radius, &photons_, callback, context};
  const float query[3] = {p.x, p.y, p.z};
  index_->tree.findNeighbors(results, query, nanoflann::SearchParams(32, 0.0f, false));
}

size_t PhotonMap::bytes() const {
  return photons_.capacity() * sizeof(Photon) + (index_ ? index_->tree.usedMemory(index_->tree) : 0);
}

}  // namespace snell
