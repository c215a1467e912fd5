// The Scene's hit queries: from a primitive and its parameters to the
// SurfaceHit every integrator shades, and the ray queries that produce them.
#include <algorithm>

#include "scene/scene.h"

namespace snell {

uint32_t Scene::shape_of(GeometryType type, uint32_t prim) const {
  const auto& starts = shape_starts_[int(type)];
  const auto it = std::upper_bound(starts.begin(), starts.end(), prim);
  return shape_ids_[int(type)][size_t(it - starts.begin()) - 1];
}

void Scene::triangle(uint32_t tri, Vec3* p0, Vec3* p1, Vec3* p2) const {
  const uint32_t* idx = &indices_[3 * size_t(tri)];
  auto vertex = [&](uint32_t i) { return Vec3{vertices_[3 * i], vertices_[3 * i + 1], vertices_[3 * i + 2]}; };
  *p0 = vertex(idx[0]);
  *p1 = vertex(idx[1]);
  *p2 = vertex(idx[2]);
}

SurfaceHit Scene::make_hit(GeometryType type, uint32_t prim, float u, float v, Vec3 ray_o, Vec3 ray_d, float t) const {
  SurfaceHit h;
  h.t = t;
  h.type = type;
  h.prim = prim;
  h.shape = shape_of(type, prim);
  switch (type) {
    case GeometryType::Triangles: {
      Vec3 p0, p1, p2;
      triangle(prim, &p0, &p1, &p2);
      const float b0 = 1 - u - v;
      // Recomputed from barycentrics; the error bound covers this sum and
      // Embree's ray-relative arithmetic on the same vertices (see hit.h).
      h.p = p0 * b0 + p1 * u + p2 * v;
      h.p_error = max(abs(p0), max(abs(p1), abs(p2))) * gamma(7);
      h.ng = normalize(cross(p1 - p0, p2 - p0));
      h.ns = h.ng;
      const ShapeData& s = shapes_[h.shape];
      if (s.normal_base >= 0) {
        const uint32_t* idx = &indices_[3 * size_t(prim)];
        auto normal = [&](uint32_t vi) {
          const size_t k = 3 * (size_t(s.normal_base) + vi - s.first_vertex);
          return Vec3{normals_[k], normals_[k + 1], normals_[k + 2]};
        };
        const Vec3 n = normal(idx[0]) * b0 + normal(idx[1]) * u + normal(idx[2]) * v;
        if (length_sq(n) > 0) {
          h.ns = normalize(n);
          // With vertex normals, they say which side is the front.
          h.ng = face_forward(h.ng, h.ns);
        }
      }
      break;
    }
    case GeometryType::Quads: {
      const QuadData& q = quads_[prim];
      h.p = q.corner + q.edge_u * u + q.edge_v * v;
      h.p_error = (abs(q.corner) + abs(q.edge_u) + abs(q.edge_v)) * gamma(7);
      h.ng = h.ns = q.normal;
      break;
    }
    case GeometryType::Spheres: {
      const SphereData& sp = sphere_data_[prim];
      // Reproject onto the sphere: Embree's float t is less exact than this.
      Vec3 n = normalize(ray_o + ray_d * t - sp.center);
      if (!is_finite(n)) n = {0, 0, 1};
      h.p = sp.center + n * sp.radius;
      h.p_error = (abs(sp.center) + Vec3{sp.radius, sp.radius, sp.radius}) * gamma(7);
      h.ng = h.ns = n;
      break;
    }
  }
  return h;
}

SurfaceHit Scene::hit_along(const Ray& ray, GeometryType type, uint32_t prim, float t_embree) const {
  const Vec3 o = ray.o, d = ray.d;
  float u = 0, v = 0, t = t_embree;
  switch (type) {
    case GeometryType::Triangles: {
      // Moller-Trumbore relative to the first vertex.
      Vec3 p0, p1, p2;
      triangle(prim, &p0, &p1, &p2);
      const Vec3 e1 = p1 - p0, e2 = p2 - p0;
      const Vec3 pv = cross(d, e2);
      const float inv_det = 1.0f / dot(e1, pv);
      const Vec3 tv = o - p0;
      const Vec3 qv = cross(tv, e1);
      u = dot(tv, pv) * inv_det;
      v = dot(d, qv) * inv_det;
      t = dot(e2, qv) * inv_det;
      // A ray Embree hit but that lies in the triangle's plane: its centre, not a NaN.
      if (!(std::isfinite(u) && std::isfinite(v))) u = v = 1.0f / 3.0f;
      break;
    }
    case GeometryType::Quads: {
      // The plane's crossing, in the parallelogram's coordinates.
      const QuadData& q = quads_[prim];
      t = dot(q.corner - o, q.normal) / dot(d, q.normal);
      const Vec3 w = (o + d * t) - q.corner;
      const Vec3 n = cross(q.edge_u, q.edge_v);
      const float inv = 1.0f / dot(n, n);
      u = dot(cross(w, q.edge_v), n) * inv;
      v = dot(cross(q.edge_u, w), n) * inv;
      if (!(std::isfinite(u) && std::isfinite(v))) u = v = 0.5f;
      break;
    }
    case GeometryType::Spheres: {
      // The crossing nearer Embree's; make_hit reprojects onto the sphere.
      const SphereData& s = sphere_data_[prim];
      const Vec3 f = o - s.center;
      const float a = dot(d, d), b = dot(f, d);
      // |f - (b/a) d|^2 instead of |f|^2 - b^2/a: no cancellation for distant origins.
      const Vec3 g = f - d * (b / a);
      const float disc = a * (s.radius * s.radius - dot(g, g));
      const float root = std::sqrt(std::max(0.0f, disc));
      const float q = b < 0 ? -b + root : -b - root;  // the crossing without cancellation
      const float t0 = q / a, t1 = q != 0 ? (dot(f, f) - s.radius * s.radius) / q : t0;
      t = std::fabs(t0 - t_embree) <= std::fabs(t1 - t_embree) ? t0 : t1;
      break;
    }
  }
  return make_hit(type, prim, u, v, o, d, t);
}

bool Scene::intersect(const Ray& ray, SurfaceHit* hit) const {
  RayHit raw;
  if (!bvh_->intersect(ray.o, ray.d, ray.t_far, &raw)) return false;
  *hit = hit_along(ray, raw.type, raw.prim, raw.t);
  return true;
}

}  // namespace snell
