#include "scene/lights.h"

#include <algorithm>

#include "core/sampling.h"
#include "scene/scene.h"

namespace snell {

// --- Geometry of area lights -----------------------------------------------------

namespace {

struct ShapePoint {
  Vec3 p, p_error, n;
};

float triangle_area(Vec3 p0, Vec3 p1, Vec3 p2) { return 0.5f * length(cross(p1 - p0, p2 - p0)); }

float shape_area(const Scene& scene, const ShapeData& shape, std::vector<double>* triangle_areas) {
  switch (shape.type) {
    case GeometryType::Triangles: {
      double total = 0;
      for (uint32_t t = 0; t < shape.prim_count; ++t) {
        Vec3 p0, p1, p2;
        scene.triangle(shape.first_prim + t, &p0, &p1, &p2);
        const double a = triangle_area(p0, p1, p2);
        if (shape.prim_count > 1) triangle_areas->push_back(a);
        total += a;
      }
      return float(total);
    }
    case GeometryType::Quads: {
      const QuadData& q = scene.quad(shape.first_prim);
      return length(cross(q.edge_u, q.edge_v));
    }
    case GeometryType::Spheres: {
      const float r = scene.sphere(shape.first_prim).radius;
      return 4.0f * kPi * r * r;
    }
  }
  return 0;
}

// A point uniformly distributed over the light's area.
ShapePoint sample_shape(const Scene& scene, const AreaLight& light, float u_select, Vec2f u) {
  const ShapeData& shape = scene.shape(light.shape);
  switch (shape.type) {
    case GeometryType::Triangles: {
      uint32_t tri = shape.first_prim;
      if (!light.triangles.empty()) {
        float p, remapped;
        tri += uint32_t(light.triangles.sample(u_select, &p, &remapped));
      }
      const Vec2f b = sample_uniform_triangle(u);
      // make_hit takes the barycentrics of p1 and p2.
      const SurfaceHit h = scene.make_hit(GeometryType::Triangles, tri, b.y, 1 - b.x - b.y, {}, {}, 0);
      return {h.p, h.p_error, h.ng};
    }
    case GeometryType::Quads: {
      // What make_hit computes for a quad, without its shape lookup: the light knows its shape.
      const QuadData& q = scene.quad(shape.first_prim);
      return {q.corner + q.edge_u * u.x + q.edge_v * u.y, (abs(q.corner) + abs(q.edge_u) + abs(q.edge_v)) * gamma(7),
              q.normal};
    }
    case GeometryType::Spheres: {
      const SphereData& s = scene.sphere(shape.first_prim);
      const Vec3 n = sample_uniform_sphere(u);
      const Vec3 p = s.center + n * s.radius;
      return {p, (abs(s.center) + Vec3{s.radius, s.radius, s.radius}) * gamma(7), n};
    }
  }
  return {};
}

double luminance_power(Rgb c) { return double(c.average()); }

}  // namespace

// --- LightSet --------------------------------------------------------------------

void LightSet::build(const Scene& scene, std::vector<AreaLight> area, std::vector<PointLight> points,
                     std::optional<Rgb> environment) {
  std::vector<double> power;
  for (auto& light : area) {
    std::vector<double> tri_areas;
    light.area = shape_area(scene, scene.shape(light.shape), &tri_areas);
    if (!tri_areas.empty()) light.triangles = Distribution1D(tri_areas);
  }
  // Lights that cannot emit (zero area or radiance) are left out.
  std::erase_if(area, [](const AreaLight& l) { return !(l.area > 0) || l.radiance.is_black(); });
  std::erase_if(points, [](const PointLight& l) { return l.intensity.is_black(); });
  area_ = std::move(area);
  points_ = std::move(points);
  for (uint32_t i = 0; i < area_.size(); ++i) {
    refs_.push_back({LightRef::Area, i});
    ref_of_area_.push_back(uint32_t(refs_.size() - 1));
    power.push_back(luminance_power(area_[i].radiance) * area_[i].area * kPi * (area_[i].two_sided ? 2 : 1));
    if (shape_to_area_.size() <= area_[i].shape) shape_to_area_.resize(area_[i].shape + 1, -1);
    shape_to_area_[area_[i].shape] = int32_t(i);
  }
  for (uint32_t i = 0; i < points_.size(); ++i) {
    refs_.push_back({LightRef::Point, i});
    power.push_back(luminance_power(points_[i].intensity) * 4 * kPi);
  }
  if (environment && !environment->is_black()) {
    has_environment_ = true;
    environment_ = *environment;
    refs_.push_back({LightRef::Environment, 0});
    ref_of_environment_ = uint32_t(refs_.size() - 1);
    const double r = scene.radius();
    power.push_back(luminance_power(environment_) * 4 * kPi * kPi * r * r);
  }
  for (double p : power) total_power_ += p;
  if (refs_.size() > 1) select_ = Distribution1D(power);
}

float LightSet::selection_probability(size_t ref) const {
  return select_.empty() ? 1.0f : select_.probability(int(ref));
}

int LightSet::area_light_of_shape(uint32_t shape) const {
  return shape < shape_to_area_.size() ? shape_to_area_[shape] : -1;
}

size_t LightSet::bytes() const {
  size_t b = area_.capacity() * sizeof(AreaLight) + points_.capacity() * sizeof(PointLight) +
             refs_.capacity() * sizeof(LightRef) + shape_to_area_.capacity() * 4 + ref_of_area_.capacity() * 4 +
             select_.bytes();
  for (const auto& l : area_) b += l.triangles.bytes();
  return b;
}

std::optional<LightSample> LightSet::sample_area(const Scene& scene, const AreaLight& light, const SurfaceHit& from,
                                                 float u_triangle, Vec2f u) const {
  const ShapePoint y = sample_shape(scene, light, u_triangle, u);
  Vec3 d = y.p - from.p;
  const float dist2 = length_sq(d);
  if (!(dist2 > 0)) return std::nullopt;
  const float dist = std::sqrt(dist2);
  const Vec3 wi = d / dist;
  const float cos_light = dot(-wi, y.n);
  if (!light.two_sided && cos_light <= 0) return std::nullopt;
  if (cos_light == 0) return std::nullopt;
  const float pdf = dist2 / (std::fabs(cos_light) * light.area);
  const Vec3 target = offset_ray_origin(y.p, y.p_error, y.n, -wi);
  return LightSample{target, wi, dist, light.radiance, pdf, false, false};
}

std::optional<LightSample> LightSet::sample(const Scene& scene, const SurfaceHit& from, Vec3 side_normal,
                                            float u_select, Vec2f u) const {
  if (refs_.empty()) return std::nullopt;
  size_t ref = 0;
  float select = 1.0f, remapped = u_select;
  if (!select_.empty()) ref = size_t(select_.sample(u_select, &select, &remapped));
  const LightRef& r = refs_[ref];
  std::optional<LightSample> s;
  switch (r.type) {
    case LightRef::Area:
      // The light choice's remapped number picks the triangle.
      s = sample_area(scene, area_[r.index], from, remapped, u);
      break;
    case LightRef::Point: {
      const PointLight& l = points_[r.index];
      const Vec3 d = l.position - from.p;
      const float dist2 = length_sq(d);
      if (!(dist2 > 0)) return std::nullopt;
      const float dist = std::sqrt(dist2);
      s = LightSample{l.position, d / dist, dist, l.intensity / dist2, 1.0f, true, false};
      break;
    }
    case LightRef::Environment: {
      // Cosine-weighted about the side being lit: exact for diffuse surfaces.
      const Vec3 local = sample_cosine_hemisphere(u);
      const float pdf = cosine_hemisphere_pdf(local.z);
      if (!(pdf > 0)) return std::nullopt;
      s = LightSample{{}, Frame(side_normal).to_world(local), kInf, environment_, pdf, false, true};
      break;
    }
  }
  if (s && !s->delta) s->pdf *= select;
  if (s && s->delta) s->pdf = select;
  return s;
}

float LightSet::pdf_area(const Scene& scene, const SurfaceHit& light_hit, Vec3 from_p) const {
  const int a = area_light_of_shape(light_hit.shape);
  if (a < 0) return 0;
  const Vec3 d = light_hit.p - from_p;
  const float dist2 = length_sq(d);
  const float cos_light = std::fabs(dot(light_hit.ng, d)) / std::sqrt(dist2);
  if (!(cos_light > 0)) return 0;
  return selection_probability(ref_of_area_[a]) * dist2 / (cos_light * area_[a].area);
}

float LightSet::pdf_environment(Vec3 wi, Vec3 side_normal) const {
  if (!has_environment_) return 0;
  return selection_probability(ref_of_environment_) * cosine_hemisphere_pdf(dot(wi, side_normal));
}

std::optional<PhotonEmission> LightSet::emit(const Scene& scene, Sampler& sampler) const {
  if (refs_.empty()) return std::nullopt;
  const float u_select = sampler.next_1d();
  const Vec2f u_pos = sampler.next_2d();
  const Vec2f u_dir = sampler.next_2d();
  const float u_extra = sampler.next_1d();
  size_t ref = 0;
  float select = 1.0f, remapped = u_select;
  if (!select_.empty()) ref = size_t(select_.sample(u_select, &select, &remapped));
  const LightRef& r = refs_[ref];
  switch (r.type) {
    case LightRef::Area: {
      const AreaLight& l = area_[r.index];
      const ShapePoint y = sample_shape(scene, l, u_extra, u_pos);
      Vec3 n = y.n;
      float sides = 1;
      if (l.two_sided) {
        sides = 2;
        if (remapped < 0.5f) n = -n;
      }
      const Vec3 dir = Frame(n).to_world(sample_cosine_hemisphere(u_dir));
      // Flux = L cos / (p_area p_dir p_side p_select) = L pi A sides / p_select.
      const Rgb flux = l.radiance * (kPi * l.area * sides / select);
      return PhotonEmission{{offset_ray_origin(y.p, y.p_error, n, dir), dir, kInf}, flux, true, n};
    }
    case LightRef::Point: {
      const PointLight& l = points_[r.index];
      const Vec3 dir = sample_uniform_sphere(u_dir);
      return PhotonEmission{{l.position, dir, kInf}, l.intensity * (4 * kPi / select), false, {}};
    }
    case LightRef::Environment: {
      // From a direction on the sphere, through a disk covering the scene.
      const Vec3 from = sample_uniform_sphere(u_dir);
      const float radius = scene.radius() * 1.01f;
      const Frame frame(from);
      const Vec2f d = sample_disk_concentric(u_pos);
      const Vec3 origin = scene.center() + (from + frame.s * d.x + frame.t * d.y) * radius;
      const Rgb flux = environment_ * (4 * kPi * kPi * radius * radius / select);
      return PhotonEmission{{origin, -from, kInf}, flux, false, {}};
    }
  }
  return std::nullopt;
}

}  // namespace snell
