// The path tracer's batched loop: one thread advances a batch of paths a
// bounce at a time, so that Embree sees packets and shading runs over arrays.
//
// Each iteration of PathBatch::run
//   1. admits new camera samples into free lanes and generates their rays;
//   2. intersects every lane's ray (RayQueue: sorted, in packets);
//   3. resolves the hits: emission (MIS-weighted after a BSDF sample), Russian
//      roulette, the camera segment's specular branches and, at its first
//      diffuse or glossy hit, the split into `split` lanes of their own;
//   4. shades the lanes at a diffuse or glossy vertex, grouped by material
//      kind: a light sample for next-event estimation and a BSDF sample for
//      the next ray (path_lanes.h);
//   5. traces the shadow rays as one batch and adds the unblocked ones;
//   6. compacts finished lanes away and hands finished samples to the film in
//      the order they were admitted.
//
// Memory is fixed when the batch is made: `lanes` path states, and rings of
// sample records and of per-ray radiance slots; nothing grows with the image.
//
// Determinism: a lane's arithmetic depends only on its own path, never on its
// neighbours, and each camera sample keeps one radiance slot per first-bounce
// ray (`split` of them). A lane adds only to the slot it owns, and a slot's
// owner passes it on only to its own continuation, so every slot is summed in
// path order. A finished sample sums its slots in slot order, and samples
// reach the film in admission order, which per pixel is sample-index order.
// So an image does not depend on the batch size, the tile size, the thread
// count or on which rays shared a packet.
//
// Where the time goes (perf, 1 thread, share of the render itself without
// process start-up; 2026-12-15 on a shared 2-core Xeon with AVX-512):
//
//   scene (settings)           Embree  shading  hits  sort+packets  lanes  camera  scalar chain
//   cornell (split 1, rr 5)      50%     14%     10%       11%        10%     6%       0%
//   underwater                   37%     24%     12%       12%        10%     1%       3%
//   underwater_reverse           34%     24%     10%       11%        11%     2%       6%
//   glass                        54%     11%     10%        8%        11%     1%       4%
//
// "shading" is the ShadeAt/ShadeSpecular kernels, "hits" the hit kernel
// (reconstruction from the primitive, emission, roulette, roles), "sort+packets"
// the ray keys, counting sort, gathers into the sorted stream and Embree
// packet loads, "lanes" compaction, split lanes, deposits and the film.
// On the pools Embree's packets trace the batch's rays in half the time of
// rtcIntersect1/rtcOccluded1, so reaching the single-ray rate means the rest
// must take no more than Embree does: 30% less than now on underwater_reverse
// and glass. No step is a quarter of the time, and the largest, the shading
// kernels, has no hot spot: its profile is flat over the sampler's hashes,
// the divisions and the square roots that the scalar code performs lane by
// lane (bit-identical on every target, so no approximations and no FMA).
// Tried and measured without a gain, so not kept: 32-bit instead of byte
// gathers of the per-shape flags (the hit kernel stayed at 5.4-5.6% of the
// samples). A deposit (2.7-2.9% of the samples on every scene) is two
// dependent loads, the sample's record and then its slot, in rings that
// outgrow L1 at 2048 lanes.
//
// On AVX2 (2026-12-23, a shared 2-core AMD EPYC, Cornell box at split 1 and
// rr_depth 5, 1 thread) two Highway 1.0.3 operations took a large part of the kernels'
// time, not the arithmetic: Compress rebuilt its 1 KiB table on the stack at
// every call, and BlendedStore is vmaskmovps, microcoded on AMD (path_kernels.cpp
// has both replacements). Before: Embree 37%, ShadeAt 17%, Hits 11%, TriangleHits
// 3%, deposit 3.5%, the tie filter 2.9%; after: Embree 49%, ShadeAt 12%, Hits 5%,
// TriangleHits 4%, deposit 3%, the tie filter 1.5-2.7%; 1.2-1.4x the rate
// (interleaved runs; tests/bench throughput and peer ratios).
// Removing the tie filter altogether would gain 11-15% more (measured, not kept).
//
// 2026-12-23 later (the same machine and scene, 64 spp, shares of all samples,
// process start-up included: ld.so 6.5%): Embree 49%, ShadeAt 11.4%, Hits 6.0%,
// TriangleHits 4.3%, the packet fill and write-back 3.0%, the tie filter 2.6%,
// the sort 1.8%, compaction's moves 1.5%, admission 1.5%, camera rays 0.6%.
// Gone since: the sorted stream (RayQueue wrote every ray into it and bvh.cpp
// copied it again into Embree's packet: GatherRays 2.0%, the packet loads 0.9%,
// the write-backs 1.2%; packets are now filled through the sort's order), the
// camera rays' lane-list scatters (1.4% -> 0.6%), a deposit's load of its
// record before its slot, and TriangleHits' 12 gathers of indices and
// vertices (4.3% -> 3.2%: on AVX2 a 16-byte load per triangle and per vertex,
// transposed). The tie filter's own code went from 2.6% to 2.1% (its valid
// mask by two SSE2 compares, its choice without a branch).
// Without the tie filter the render took 0.92-0.96x the time here (the lower
// figures of 10 interleaved runs; not kept). Re-tracing with the filter only
// the rays whose hit could be a tie was considered and not built: a tied
// partner need not be near the hit. For a ray grazing a plane, Embree's t
// for that plane's primitive is off by up to its rounding over the cosine,
// so the ray point at that t lies within a rounding of the plane (the errors
// of T and of the denominator cancel there), not of the primitive: any
// primitive whose plane passes within a rounding of a hit can tie with it,
// however far away along the ray it is. A per-primitive or per-cell "may tie"
// flag must then cover the rounding-thin sheet of every primitive's plane
// through the scene, which on a mesh is everything; near-edge tests on the
// returned hit do not bound it.
//
// The photon mapper does not run on this loop. Its profile (the same
// conditions; underwater 4 passes / cornell 8 passes): Embree 10% / 25%,
// k-d tree lookups 37% / 20%, k-d tree build 12% / 10%, photon and camera
// path shading, the sampler, splatting and the kernel the rest. Were Embree
// twice as fast in packets (the packet ceiling is 2.3-2.6x the single-ray one
// on these scenes) and photon shading (about 15%) twice as fast over lanes, pm
// would gain at most 1.14x (underwater) to 1.25x (cornell); the lookups, which
// dominate, do not batch this way. That bound is below what a second batched
// loop with photon deposits in a fixed order would cost to build and keep
// bit-identical, so it is left for a later issue (tests/bench reports pm's
// rates per wall and per CPU second).
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>

#include "core/lanes.h"
#include "integrators/common.h"
#include "integrators/kernel_scene.h"
#include "integrators/path_kernels.h"
#include "integrators/path_lanes.h"
#include "integrators/ray_queue.h"

namespace snell {

// What the path tracer's parameters say (path.h documents them).
// From the scene's integrator (path_settings); scene.proto holds the defaults,
// so none is written here.
struct PathSettings {
  uint32_t max_depth{}, rr_depth{}, split{};
  bool eta_scaling{};
  // Not a parameter: path_settings never sets it, so no scene reaches it.
  // Tests set it to measure what the eta-free rule buys
  // (tests/renderer/test_russian_roulette.cpp): roulette then reads the full
  // throughput, with its eta^2 factors and the first bounce's 1 / split share.
  bool roulette_on_full_throughput = false;
};

// The throughput Russian roulette reads: normally the one without the eta^2
// factors (path.h says why). For the batched loop's lanes and the reference's
// single path alike.
template <typename Throughput>
const Throughput& roulette_throughput(const PathSettings& settings, const Throughput& beta, const Throughput& rr) {
  return settings.roulette_on_full_throughput ? beta : rr;
}

// Russian roulette never keeps a path for sure: with albedo near 1 the
// expected path length is then bounded (1 / (1 - 0.95) = 20 bounces past rr_depth).
inline constexpr float kMaxSurvival = 0.95f;

struct BatchOptions {
  // Paths in flight per thread (rounded up to a multiple of 16 and to at least
  // `split`). Larger batches sort into more coherent packets: on the Cornell
  // box (1 thread, 4 spp) 256 lanes ran at 8.3 Mrays/s, 512 at 8.7, 1024 at
  // 9.1, 2048 at 9.5, 4096 at 9.6; the pools and the glass scene gained 1-3%
  // from 2048 to 4096 and lost at 8192. 2048 lanes take about 1 MB per
  // thread (path_state_bytes), 4096 twice that.
  uint32_t lanes = 2048;
  RayLog* log = nullptr;  // sees every ray stream before Embree does (benchmarks)
};

// The pixel samples a batch renders: every pixel of rect, sample indices
// [first, first + count), pixels row by row and each pixel's samples in order.
struct BatchWork {
  Rect rect;
  uint64_t first = 0;
  uint32_t count = 1;
  uint64_t seed = 0;
};

class PathBatch {
 public:
  // `kernel_scene` is the scene's flat view, shared by the batches of every thread.
  PathBatch(const Scene& scene, const KernelScene& kernel_scene, const PathSettings& settings,
            const BatchOptions& options);
  ~PathBatch();
  PathBatch(const PathBatch&) = delete;
  PathBatch& operator=(const PathBatch&) = delete;

  // Render `work` into out (which covers work.rect). Returns early, leaving out
  // partial, when *cancel becomes true.
  void run(const BatchWork& work, TileBuffer& out, const std::atomic<bool>* cancel, Counters& counters);
  // The batch's fixed memory: path states, ray queues and sample rings.
  size_t bytes() const;
  uint32_t lanes() const { return capacity_; }

 private:
  struct Rings;
  bool admit(const BatchWork& work);
  void trace_closest();
  void resolve_hits();
  void chain_hit(uint32_t lane);
  void expand_at_first_bounce(uint32_t lane);
  void specular_branches(uint32_t lane);
  void queue_for_shading(uint32_t lane);
  void shade();
  void shade_nonspecular(LaneRole role, uint32_t* list, uint32_t count, ShadowSink& sink);
  void shade_scalar(uint32_t lane);
  void pad_list(uint32_t* list, uint32_t n) const;
  void trace_shadows();
  void compact();
  void retire(TileBuffer& out);
  uint32_t new_lane_like(uint32_t lane);
  void finish(uint32_t lane);
  void finish_slots(uint32_t record, uint32_t slots);
  void deposit(uint32_t lane);

  const Scene& scene_;
  const KernelScene& kscene_;
  const PathSettings settings_;
  RayLog* log_;
  uint32_t capacity_;
  PathLanes lanes_;
  RayQueue closest_, shadow_;
  std::unique_ptr<Rings> rings_;
  LaneArray<uint32_t> scalar_list_, diffuse_list_, specular_list_, glossy_list_, scalar_shade_list_;
  LaneLists lists_;
  uint32_t active_ = 0;     // lanes [0, active_) hold paths
  uint32_t reserved_ = 0;   // first-bounce rays the live lanes stand for; never above capacity_
  // Where admission stands in the work.
  int cursor_x_ = 0, cursor_y_ = 0;
  uint64_t cursor_i_ = 0;
  bool cursor_done_ = false;
  uint64_t pixel_key_ = 0;  // the sampler key of the cursor's pixel
  bool pixel_key_valid_ = false;
  Counters* counters_ = nullptr;
  uint64_t seed_ = 0;
};

}  // namespace snell
