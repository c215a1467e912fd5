// One pass's photon map: photons traced from the lights with the adjoint
// BSDFs and stored at diffuse and glossy hits, in a nanoflann kd-tree.
//
// The map of pass k depends only on (scene, seed, k, parameters): photon i of
// pass k draws its numbers from the photon stream keyed by k at index i, and
// photons are traced in fixed chunks concatenated in order. Any worker can
// rebuild any pass's map, with any number of threads, bit for bit.
#pragma once

#include <atomic>
#include <memory>
#include <vector>

#include "core/math.h"
#include "scene/scene.h"

namespace snell {

struct Photon {
  Vec3 p;      // where it landed
  Vec3 wi;     // unit direction back toward where it came from
  Vec3 n;      // geometric normal on the side it arrived from
  Rgb flux;    // power, before dividing by the photons emitted
};

struct PhotonTraceOptions {
  uint64_t seed = 0;
  uint32_t pass = 0;
  uint32_t photons = 100000;   // emitted
  uint32_t max_depth = 12;     // segments from the light
  bool store_direct = false;   // keep photons that hit a surface straight from a light
};

// When a build gives up: on a cancel flag, or when the map would outgrow a budget.
struct PhotonBuildLimits {
  const std::atomic<bool>* cancel = nullptr;
  uint64_t max_bytes = UINT64_MAX;
};

struct PhotonBuild;

class PhotonMap {
 public:
  // Trace and build, in parallel in the calling task arena.
  static std::unique_ptr<PhotonMap> build(const Scene& scene, const PhotonTraceOptions& options);
  // The same within limits: tracing stops, and no index is built, as soon as
  // the cancel flag is set or the photons stored outgrow max_bytes.
  static PhotonBuild build(const Scene& scene, const PhotonTraceOptions& options, const PhotonBuildLimits& limits);
  // A map of given photons, as if `emitted` had been traced (tests, tools).
  static std::unique_ptr<PhotonMap> from_photons(std::vector<Photon> photons, uint64_t emitted);
  ~PhotonMap();

  // Call f(photon, squared distance) for every photon within radius of p.
  template <typename F>
  void for_each_within(Vec3 p, float radius, F&& f) const;

  const std::vector<Photon>& photons() const { return photons_; }
  uint64_t emitted() const { return emitted_; }
  uint64_t rays() const { return rays_; }
  size_t bytes() const;
  // The most a map of this many photons takes, index included (a test checks
  // bytes() against it; the kd-tree took 10 bytes a photon on the example
  // scenes), so a build can stop before it outgrows its budget.
  static constexpr uint64_t max_bytes(uint64_t photons) { return photons * (sizeof(Photon) + 24) + (64 << 10); }

 private:
  PhotonMap() = default;
  struct Index;
  void visit(Vec3 p, float radius, void (*callback)(void*, const Photon&, float), void* context) const;

  std::vector<Photon> photons_;
  std::unique_ptr<Index> index_;
  uint64_t emitted_ = 0;
  uint64_t rays_ = 0;
};

struct PhotonBuild {
  enum class Status { Built, Cancelled, OverBudget };
  Status status = Status::Built;
  std::unique_ptr<PhotonMap> map;  // when Built
  uint64_t bytes = 0;              // the map's; when OverBudget, what the whole map would take, extrapolated
};

template <typename F>
void PhotonMap::for_each_within(Vec3 p, float radius, F&& f) const {
  visit(
      p, radius, [](void* ctx, const Photon& ph, float d2) { (*static_cast<F*>(ctx))(ph, d2); },
      const_cast<void*>(static_cast<const void*>(&f)));
}

// Trace one photon path, appending what it stores. Exposed for tests.
void trace_photon(const Scene& scene, const PhotonTraceOptions& options, uint64_t index, std::vector<Photon>& out,
                  uint64_t& rays);

}  // namespace snell
