// The scene's lights: area emission on shapes, point lights, and a constant
// environment. Next-event estimation picks a light in proportion to its power;
// photons are emitted the same way. The selection table exists only when the
// scene has more than one light, and a mesh light's triangle table only when it
// has more than one triangle.
#pragma once

#include <optional>
#include <vector>

#include "core/math.h"
#include "core/sampler.h"
#include "core/sampling.h"
#include "scene/hit.h"

namespace snell {

class Scene;

struct AreaLight {
  uint32_t shape;
  Rgb radiance;
  bool two_sided;
  float area;
  Distribution1D triangles;  // mesh lights with more than one triangle
};

struct PointLight {
  Vec3 position;
  Rgb intensity;
};

struct LightSample {
  Vec3 p;          // point on the light (offset off its surface for area lights)
  Vec3 wi;         // unit direction from the shading point to the light
  float distance;  // to p; infinite for the environment
  Rgb radiance;    // arriving along -wi (intensity / d^2 for point lights)
  float pdf;       // solid angle density including the light's selection probability; 1 for delta
  bool delta;      // point light: no MIS
  bool infinite;   // environment: the shadow ray has no end point
};

struct PhotonEmission {
  Ray ray;
  Rgb flux;  // power carried by this photon, already divided by every pdf
  bool from_area_light;
  Vec3 light_normal;
};

struct LightRef {
  enum Type : uint8_t { Area, Point, Environment } type;
  uint32_t index;
};

class LightSet {
 public:
  void build(const Scene& scene, std::vector<AreaLight> area, std::vector<PointLight> points,
             std::optional<Rgb> environment);

  bool empty() const { return refs_.empty(); }
  // NEE toward a light from hit p, with the hemisphere facing wo (for the
  // environment's cosine sampling).
  std::optional<LightSample> sample(const Scene& scene, const SurfaceHit& from, Vec3 side_normal, float u_select,
                                    Vec2f u) const;
  // Solid-angle pdf that sample() would have produced this direction toward an
  // emitting shape hit at `light_hit`, from `from_p`, including selection.
  float pdf_area(const Scene& scene, const SurfaceHit& light_hit, Vec3 from_p) const;
  float pdf_environment(Vec3 wi, Vec3 side_normal) const;
  const Rgb* environment() const { return has_environment_ ? &environment_ : nullptr; }
  int area_light_of_shape(uint32_t shape) const;
  // The probability that sample() picks area light `a` (pdf_area's factor).
  float area_selection_probability(uint32_t a) const { return selection_probability(ref_of_area_[a]); }
  const std::vector<LightRef>& refs() const { return refs_; }
  const std::vector<PointLight>& point_lights() const { return points_; }
  const std::vector<AreaLight>& area_lights() const { return area_; }

  // Photon emission: a light chosen by power, a point and a direction on it.
  std::optional<PhotonEmission> emit(const Scene& scene, Sampler& sampler) const;

  size_t count() const { return refs_.size(); }
  bool has_selection_table() const { return !select_.empty(); }
  size_t bytes() const;
  double total_power() const { return total_power_; }

 private:
  float selection_probability(size_t ref) const;
  std::optional<LightSample> sample_area(const Scene& scene, const AreaLight& light, const SurfaceHit& from,
                                         float u_triangle, Vec2f u) const;

  std::vector<AreaLight> area_;
  std::vector<PointLight> points_;
  Rgb environment_;
  bool has_environment_ = false;
  std::vector<LightRef> refs_;
  std::vector<int32_t> shape_to_area_;  // only as long as the last emitting shape
  std::vector<uint32_t> ref_of_area_;   // area light -> index in refs_
  uint32_t ref_of_environment_ = 0;
  Distribution1D select_;               // only with more than one light
  double total_power_ = 0;
};

}  // namespace snell
