// The built scene: geometry arrays, the BVH over them, materials, lights and
// the camera. Immutable after build_scene; shared by every render thread.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "embree/bvh.h"
#include "materials/material.h"
#include "scene.pb.h"
#include "scene/camera.h"
#include "scene/hit.h"
#include "scene/lights.h"
#include "snell/scene.h"

namespace snell {

struct ShapeData {
  GeometryType type;
  uint32_t first_prim = 0;  // first primitive within its geometry type
  uint32_t prim_count = 0;
  uint32_t material = 0;
  int32_t normal_base = -1;  // index of the shape's first vertex normal; -1: no shading normals
  uint32_t first_vertex = 0; // triangles: index of the shape's first vertex
  Rgb emission;              // radiance of an area light, black otherwise
  bool two_sided_emission = false;
};

struct QuadData {
  Vec3 corner, edge_u, edge_v, normal;
};

struct SphereData {
  Vec3 center;
  float radius;
};

class Scene {
 public:
  bool intersect(const Ray& ray, SurfaceHit* hit) const;
  bool occluded(const Ray& ray) const { return bvh_->occluded(ray.o, ray.d, ray.t_far); }
  // The BVH, for the batched queries of the path tracer.
  const Bvh& bvh() const { return *bvh_; }
  // The hit record of a ray that Embree found crossing primitive `prim`, with
  // t, u and v recomputed here in plain float arithmetic (no FMA): Embree's own
  // differ in their last bits between the ISAs it dispatches to and between
  // its single-ray and packet kernels, and an image must not depend on the
  // machine or on the packet a ray was traced in. `t_embree` only picks a
  // sphere's near or far crossing.
  SurfaceHit hit_along(const Ray& ray, GeometryType type, uint32_t prim, float t_embree) const;

  const Material& material_of(const SurfaceHit& hit) const { return *materials_[shapes_[hit.shape].material]; }
  const ShapeData& shape(uint32_t index) const { return shapes_[index]; }
  // Radiance an area light emits from hit toward wo (unit, away from the surface).
  Rgb emitted(const SurfaceHit& hit, Vec3 wo) const {
    const ShapeData& s = shapes_[hit.shape];
    if (s.emission.is_black()) return {};
    return (s.two_sided_emission || dot(wo, hit.ng) > 0) ? s.emission : Rgb{};
  }
  const Camera& camera() const { return camera_; }
  const LightSet& lights() const { return lights_; }
  const v1::BuildReport& report() const { return report_; }
  Vec3 center() const { return center_; }
  float radius() const { return radius_; }  // of the bounding sphere

  // Geometry of primitives, for sampling points on area lights.
  void triangle(uint32_t tri, Vec3* p0, Vec3* p1, Vec3* p2) const;
  const QuadData& quad(uint32_t q) const { return quads_[q]; }
  const SphereData& sphere(uint32_t s) const { return sphere_data_[s]; }
  // The raw arrays, for vector code that gathers from them.
  const float* triangle_vertices() const { return vertices_.data(); }
  const uint32_t* triangle_indices() const { return indices_.data(); }
  const float* vertex_normals() const { return normals_.data(); }
  size_t shape_count() const { return shapes_.size(); }
  const Material& material_of_shape(uint32_t shape) const { return *materials_[shapes_[shape].material]; }
  // A hit record for a point given by primitive and parameters, as a ray would produce it.
  SurfaceHit make_hit(GeometryType type, uint32_t prim, float u, float v, Vec3 ray_o, Vec3 ray_d, float t) const;

 private:
  friend class SceneBuilder;
  uint32_t shape_of(GeometryType type, uint32_t prim) const;

  std::vector<ShapeData> shapes_;
  std::vector<std::unique_ptr<Material>> materials_;
  std::vector<float> vertices_;    // x y z, padded for Embree
  std::vector<uint32_t> indices_;  // 3 per triangle
  std::vector<float> normals_;     // only for shapes with shading normals
  std::vector<QuadData> quads_;
  std::vector<float> quad_vertices_;
  std::vector<uint32_t> quad_indices_;
  std::vector<SphereData> sphere_data_;
  std::vector<float> spheres_;     // x y z r for Embree
  std::vector<uint32_t> shape_starts_[3];  // first primitive of each shape, per geometry type
  std::vector<uint32_t> shape_ids_[3];     // the shape each start belongs to
  std::unique_ptr<Bvh> bvh_;
  std::shared_ptr<Device> device_;
  Camera camera_;
  LightSet lights_;
  Vec3 center_;
  float radius_ = 1;
  v1::BuildReport report_;
};

}  // namespace snell
