// The scene's acceleration structure: one Embree geometry per shape type the
// scene uses (triangles, quads, spheres), built over Snell's own arrays,
// which Embree shares rather than copies.
#pragma once

#include <cstdint>
#include <span>

#include "core/math.h"
#include "embree/device.h"

namespace snell {

enum class GeometryType : uint8_t { Triangles = 0, Quads = 1, Spheres = 2 };

// Arrays the geometries are built from. They must outlive the Bvh.
struct GeometryArrays {
  std::span<const float> triangle_vertices;  // x y z per vertex (Embree wants 16-byte tail padding)
  std::span<const uint32_t> triangle_indices;
  std::span<const float> quad_vertices;      // 4 vertices per quad
  std::span<const uint32_t> quad_indices;
  std::span<const float> spheres;            // x y z r per sphere
};

struct RayHit {
  float t = 0, u = 0, v = 0;
  GeometryType type = GeometryType::Triangles;
  uint32_t prim = 0;  // primitive index within its geometry type
  Vec3 ng;            // Embree's unnormalised geometric normal
};

// A stream of rays for the packet queries, in structure-of-arrays form: ray i
// starts at (ox[i], oy[i], oz[i]), goes along (dx[i], dy[i], dz[i]) and covers
// t in [0, t_far[i]]. Every array is 64-byte aligned and holds a multiple of 16
// entries, so whole packets are read without a tail case.
struct RayStream {
  const float* ox;
  const float* oy;
  const float* oz;
  const float* dx;
  const float* dy;
  const float* dz;
  const float* t_far;
};

// Closest hits of a stream: prim[i] is kNoHit for a miss. Only the primitive
// (and a t to tell a sphere's two crossings apart) is returned: Embree's t, u
// and v differ in their last bits between the ISAs it dispatches to, so the
// renderer recomputes them in arithmetic of its own (scene/scene.cpp).
inline constexpr uint32_t kNoHit = 0xFFFFFFFFu;
struct HitStream {
  uint32_t* prim;
  uint8_t* type;  // GeometryType
  float* t;
};

// Closest hits written where the rays were read from (intersect_gathered):
// the hit of ray order[j] goes to prim[order[j]], type[order[j]], t[order[j]].
// The type is a full word here, as a batch's lanes keep it.
struct ScatteredHits {
  uint32_t* prim;
  uint32_t* type;  // GeometryType
  float* t;
};

class Bvh {
 public:
  Bvh(Device& device, const GeometryArrays& arrays);
  ~Bvh();
  Bvh(const Bvh&) = delete;
  Bvh& operator=(const Bvh&) = delete;

  // Closest hit with t in [0, t_far]; of primitives met at one t, the least
  // (geometry, primitive), so that every query below agrees (bvh.cpp, ties).
  bool intersect(Vec3 origin, Vec3 dir, float t_far, RayHit* hit) const;
  // Any hit with t in [0, t_far].
  bool occluded(Vec3 origin, Vec3 dir, float t_far) const;

  // The same queries for the first n rays of a stream, in packets of
  // packet_width() rays taken in stream order, with Embree's coherent or its
  // incoherent packet traversal. The caller sorts the stream so that
  // neighbours are alike (integrators/ray_queue.h): the coherent traversal
  // then mostly pays (see the .cpp for the measurements).
  void intersect_stream(const RayStream& rays, size_t n, const HitStream& hits, bool coherent = true) const;
  // occluded[i] = 1 when ray i is blocked, 0 when it is not.
  void occluded_stream(const RayStream& rays, size_t n, uint8_t* occluded, bool coherent = true) const;
  // The same queries for the rays order[0 .. n) of unsorted arrays, the
  // packets filled straight from them and the answers written back to the
  // same entries: a sorted stream would copy every ray twice (into the
  // stream, then into Embree's packet) and every answer twice. rays.t_far
  // may be null (infinite); the arrays need no alignment or padding here.
  void intersect_gathered(const RayStream& rays, const uint32_t* order, size_t n, const ScatteredHits& hits,
                          bool coherent = true) const;
  void occluded_gathered(const RayStream& rays, const uint32_t* order, size_t n, uint8_t* occluded,
                         bool coherent = true) const;
  // 16, 8 or 4: the widest packet Embree traces natively on this CPU.
  int packet_width() const { return packet_width_; }

  int64_t bytes() const { return bytes_; }
  int geometry_count() const { return geometries_; }

 private:
  void* scene_ = nullptr;  // RTCScene
  int64_t bytes_ = 0;
  int geometries_ = 0;
  int packet_width_ = 4;
  uint32_t geom_type_[3] = {0, 0, 0};  // Embree geometry id -> GeometryType
};

}  // namespace snell
