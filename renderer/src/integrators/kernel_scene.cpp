#include "integrators/kernel_scene.h"

namespace snell {
namespace {

void push3(std::vector<float>* to, Vec3 v) {
  to[0].push_back(v.x);
  to[1].push_back(v.y);
  to[2].push_back(v.z);
}

}  // namespace

KernelScene::KernelScene(const Scene& scene) {
  const v1::BuildReport& report = scene.report();
  tri_vertices = scene.triangle_vertices();
  tri_indices = scene.triangle_indices();
  normals = scene.vertex_normals();
  tri_shape.assign(report.triangles(), 0);
  quad_shape.assign(report.quads(), 0);
  sphere_shape.assign(report.spheres(), 0);
  has_triangles = report.triangles() > 0;
  has_quads = report.quads() > 0;
  has_spheres = report.spheres() > 0;
  const LightSet& lights = scene.lights();
  for (uint32_t s = 0; s < scene.shape_count(); ++s) {
    const ShapeData& shape = scene.shape(s);
    std::vector<uint32_t>& owner = shape.type == GeometryType::Triangles ? tri_shape
                                   : shape.type == GeometryType::Quads   ? quad_shape
                                                                         : sphere_shape;
    for (uint32_t p = 0; p < shape.prim_count; ++p) owner[shape.first_prim + p] = s;
    normal_base.push_back(shape.normal_base);
    first_vertex.push_back(int32_t(shape.first_vertex));
    const MaterialParams m = scene.material_of_shape(s).params();
    kind.push_back(uint8_t(m.kind));
    push3(albedo, {m.reflectance.r, m.reflectance.g, m.reflectance.b});
    alpha.push_back(m.alpha);
    interior_ior.push_back(m.interior_ior);
    exterior_ior.push_back(m.exterior_ior);
    push3(emission, {shape.emission.r, shape.emission.g, shape.emission.b});
    two_sided.push_back(shape.two_sided_emission ? 1 : 0);
    const int a = lights.area_light_of_shape(s);
    light_selection.push_back(a >= 0 ? lights.area_selection_probability(uint32_t(a)) : 0.0f);
    light_area.push_back(a >= 0 ? lights.area_lights()[size_t(a)].area : 1.0f);
  }
  for (uint32_t q = 0; q < report.quads(); ++q) {
    const QuadData& d = scene.quad(q);
    push3(quad_corner, d.corner);
    push3(quad_u, d.edge_u);
    push3(quad_v, d.edge_v);
    push3(quad_normal, d.normal);
    // make_hit's bound for a quad, the same expression.
    push3(quad_error, (abs(d.corner) + abs(d.edge_u) + abs(d.edge_v)) * gamma(7));
  }
  for (uint32_t s = 0; s < report.spheres(); ++s) {
    const SphereData& d = scene.sphere(s);
    push3(sphere_center, d.center);
    sphere_radius.push_back(d.radius);
    push3(sphere_error, (abs(d.center) + Vec3{d.radius, d.radius, d.radius}) * gamma(7));
  }
  // The light, when it is one quad.
  if (lights.count() == 1 && lights.refs()[0].type == LightRef::Area) {
    const AreaLight& l = lights.area_lights()[lights.refs()[0].index];
    const ShapeData& shape = scene.shape(l.shape);
    if (shape.type == GeometryType::Quads) {
      const QuadData& q = scene.quad(shape.first_prim);
      single_quad_light = true;
      // sample_shape's point on a quad and its bound, the same expressions.
      light = {q.corner, q.edge_u, q.edge_v, q.normal, (abs(q.corner) + abs(q.edge_u) + abs(q.edge_v)) * gamma(7),
               l.radiance, l.area, l.two_sided};
    }
  }
}

}  // namespace snell
