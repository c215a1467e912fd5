// The scene flattened into arrays for the path tracer's vector kernels: what
// they gather per lane (a primitive's vertices, a shape's material and
// emission, the light) indexed by primitive or shape, every value computed
// exactly as the scalar code computes it.
#pragma once

#include <cstdint>
#include <vector>

#include "core/math.h"
#include "scene/scene.h"

namespace snell {

struct KernelScene {
  explicit KernelScene(const Scene& scene);

  // Geometry, by primitive within its type.
  const float* tri_vertices = nullptr;   // x y z per vertex, readable one float past the last (Scene pads it)
  const uint32_t* tri_indices = nullptr;  // 3 per triangle
  const float* normals = nullptr;         // x y z per vertex of shapes with shading normals
  std::vector<uint32_t> tri_shape, quad_shape, sphere_shape;
  std::vector<float> quad_corner[3], quad_u[3], quad_v[3], quad_normal[3], quad_error[3];
  std::vector<float> sphere_center[3], sphere_radius, sphere_error[3];

  // By shape.
  std::vector<int32_t> normal_base;     // first normal of the shape's vertices; -1: none
  std::vector<int32_t> first_vertex;
  std::vector<uint8_t> kind;            // MaterialKind
  std::vector<float> albedo[3];         // reflectance
  std::vector<float> alpha;             // rough conductor: GGX alpha
  std::vector<float> interior_ior, exterior_ior;
  std::vector<float> emission[3];
  std::vector<uint8_t> two_sided;
  std::vector<float> light_selection;   // area light on the shape: its selection probability; 0 if none
  std::vector<float> light_area;

  // Next-event estimation in the kernels covers a scene lit by a single
  // parallelogram (quad) area light, the common case; others take the
  // scalar path (LightSet::sample).
  bool single_quad_light = false;
  struct QuadLight {
    Vec3 corner, edge_u, edge_v, normal, error;
    Rgb radiance;
    float area = 0;
    bool two_sided = false;
  } light;

  bool has_triangles = false, has_quads = false, has_spheres = false;
};

}  // namespace snell
