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

class Bvh {
 public:
  Bvh(Device& device, const GeometryArrays& arrays);
  ~Bvh();
  Bvh(const Bvh&) = delete;
  Bvh& operator=(const Bvh&) = delete;

  // Closest hit with t in [0, t_far].
  bool intersect(Vec3 origin, Vec3 dir, float t_far, RayHit* hit) const;
  // Any hit with t in [0, t_far].
  bool occluded(Vec3 origin, Vec3 dir, float t_far) const;

  int64_t bytes() const { return bytes_; }
  int geometry_count() const { return geometries_; }

 private:
  void* scene_ = nullptr;  // RTCScene
  int64_t bytes_ = 0;
  int geometries_ = 0;
  uint32_t geom_type_[3] = {0, 0, 0};  // Embree geometry id -> GeometryType
};

}  // namespace snell
