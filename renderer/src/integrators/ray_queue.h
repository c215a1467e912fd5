// The rays one bounce of a batch of paths traces, sorted so that Embree's
// packet queries pay, and the hook that records them for the benchmark.
//
// Sorting: rays are ordered by the octant of their direction, then by the cell
// of their origin along a Morton curve over the scene's bounding box, with one
// counting pass over the keys. Neighbours in a packet then mostly share a
// direction octant and a region of space, which is what Embree's coherent
// packet traversal needs (embree/bvh.cpp has the measured rates). Four cells
// per axis (9-bit keys, one pass) traced as fast as sixteen (15-bit keys, two
// passes) on the example scenes and sort in a third of the time; unsorted
// incoherent packets made the renderer 20% slower (Cornell box, 1 thread). The order only decides which rays share a packet: a
// ray's primitive does not depend on its packet, even where it meets several
// at one t (embree/bvh.cpp, ties), and its hit is recomputed from the
// primitive (Scene::hit_along), so the image does not depend on the order.
#pragma once

#include <cstdint>

#include "core/lanes.h"
#include "embree/bvh.h"
#include "integrators/path_kernels.h"

namespace snell {

enum class RayKind : uint8_t { Closest, Shadow };

// Sees every stream of rays in the order it goes to Embree (tests/bench
// records them to replay through Embree alone).
class RayLog {
 public:
  virtual ~RayLog() = default;
  virtual void record(RayKind kind, const RayStream& rays, size_t n) = 0;
};

// Embree's coherent packet traversal beats its incoherent one on most scenes,
// not on all (the glass blob's rays trace 6% faster incoherent, the Cornell
// box's 36% slower), so each queue measures both on its own rays and uses the
// faster one. A measuring call traces alternate packets of one stream each
// way and times them, so both see the same kind of rays; the first calls
// measure, and then one call in kProbeEvery. Only speed depends on the
// choice, never a hit: both traversals keep the least of tied primitives
// (embree/bvh.cpp). Before they did, the timed choice decided ties.
class TraversalChoice {
 public:
  bool measuring() const;
  bool coherent() const { return cost_[1] <= cost_[0]; }
  void record(const double seconds[2], const size_t rays[2]);
  void skip() { ++calls_; }

 private:
  double cost_[2] = {0, 0};  // seconds per ray, running average; [1]: coherent
  uint32_t calls_ = 0;
};

class RayQueue {
 public:
  RayQueue(size_t capacity, Vec3 scene_center, float scene_radius);

  void clear() { n_ = 0; }
  size_t size() const { return n_; }
  // Append a ray on behalf of `owner` (a lane); entries keep the push order.
  void push(uint32_t owner, Vec3 o, Vec3 d, float t_far) {
    const size_t i = n_++;
    owner_[i] = owner;
    ox_[i] = o.x;
    oy_[i] = o.y;
    oz_[i] = o.z;
    dx_[i] = d.x;
    dy_[i] = d.y;
    dz_[i] = d.z;
    t_far_[i] = t_far;
  }
  uint32_t owner(size_t entry) const { return owner_[entry]; }
  // The arrays behind push, for kernels that append whole vectors (which may
  // write a vector past the new end: the arrays have that padding).
  ShadowSink sink() {
    return {owner_.data(), ox_.data(), oy_.data(), oz_.data(), dx_.data(), dy_.data(), dz_.data(), t_far_.data(), n_};
  }
  void set_size(size_t n) { n_ = n; }

  // Closest hits of the rays (o[i], d[i]) over t in [0, inf), i < n, straight
  // from a batch's arrays, into prim[i] (kNoHit for a miss), type[i] and t[i].
  void intersect_dense(const Bvh& bvh, RayLog* log, const Vec3Lanes& o, const Vec3Lanes& d, size_t n, uint32_t* prim,
                       uint32_t* type, float* t);
  // Whether each entry is blocked.
  void occluded(const Bvh& bvh, RayLog* log);
  bool blocked(size_t entry) const { return blocked_[entry] != 0; }

  size_t bytes() const;

 private:
  // order_: the rays of arrays (the entries, or a batch's lanes) in sorted
  // order. Embree's packets are filled from the arrays through it
  // (Bvh::intersect_gathered), so the sorted stream itself is written only
  // for a log.
  void sort(const RayStream& rays, size_t n);
  RayStream entries() const {
    return {ox_.data(), oy_.data(), oz_.data(), dx_.data(), dy_.data(), dz_.data(), t_far_.data()};
  }
  void log_sorted(RayLog* log, RayKind kind, const RayStream& rays, size_t n);

  size_t n_ = 0;
  size_t capacity_ = 0;  // entries, padding included
  TraversalChoice traversal_;
  Vec3 lo_;
  float cells_per_unit_ = 1;
  LaneArray<uint32_t> owner_;
  LaneArray<float> ox_, oy_, oz_, dx_, dy_, dz_, t_far_;  // entries, push order
  LaneArray<uint32_t> key_;
  LaneArray<uint32_t> order_;                             // sorted position -> entry
  LaneArray<float> sx_, sy_, sz_, sdx_, sdy_, sdz_, st_;  // the sorted stream, for a log only (empty without one)
  LaneArray<uint8_t> blocked_;                            // results, push order
};

}  // namespace snell
