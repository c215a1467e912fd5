// Why the ray-offset bound and the shadow epsilon are the size they are.
#include <gtest/gtest.h>

#include <cmath>

#include "core/sampling.h"
#include "scene/scene.h"
#include "support.h"

namespace snell::test {
namespace {

struct Placement {
  const char* name;
  float size;    // edge of the triangle
  Vec3 origin;   // where it sits
};

// Triangles at the scales and positions the scale-invariance tests use, plus
// axis-aligned ones through the origin (a floor at y = 0 has an exact y).
const Placement kPlacements[] = {
    {"unit_at_origin", 1, {0, 0, 0}},       {"milli", 1e-3f, {0, 0, 0}},
    {"ten_thousand", 1e4f, {0, 0, 0}},      {"unit_far_away", 1, {1e4f, 2e4f, -3e4f}},
    {"milli_off_origin", 1e-3f, {3, 1, 2}},
};

std::shared_ptr<const Scene> one_triangle(const Placement& p, bool axis_aligned) {
  const float s = p.size;
  const Vec3 a = p.origin, b = p.origin + (axis_aligned ? Vec3{s, 0, 0} : Vec3{s, 0.3f * s, 0.1f * s}),
             c = p.origin + (axis_aligned ? Vec3{0, 0, -s} : Vec3{0.2f * s, 0.4f * s, -s});
  char json[1024];
  std::snprintf(json, sizeof json,
                R"({"shapes": [{"mesh": {"positions": [%.9g, %.9g, %.9g, %.9g, %.9g, %.9g, %.9g, %.9g, %.9g],
                                          "indices": [0, 1, 2]}}]})",
                a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z);
  return build(scene_from_json(json));
}

// Shoot rays at the triangle, then from each hit a ray away from it (half
// reflected, half transmitted, many near grazing). In a one-triangle scene any
// hit of that second ray is a self-intersection. Returns the fraction.
double self_hit_fraction(const Scene& scene, const Placement& p, float offset_scale, bool pbrt_projection) {
  Sampler sampler(11, Stream::Test, 0, 0);
  int self_hits = 0, tried = 0;
  const Vec3 centre = p.origin + Vec3{0.3f, 0.1f, -0.3f} * p.size;
  for (int i = 0; i < 20000; ++i) {
    Sampler s = sampler.at_index(uint64_t(i));
    const Vec3 from = centre + sample_uniform_sphere(s.next_2d()) * (3 * p.size);
    SurfaceHit hit;
    if (!scene.intersect({from, normalize(centre - from), kInf}, &hit)) continue;
    // A direction on either side, cos(theta) from 1 down to ~1e-4.
    Vec3 local = sample_cosine_hemisphere(s.next_2d());
    local.z = std::max(local.z * local.z * local.z, 1e-4f);
    local = normalize(local);
    const bool transmit = s.next_1d() < 0.5f;
    Vec3 dir = Frame(hit.ng).to_world(local);
    if (transmit == (dot(from - hit.p, hit.ng) > 0)) dir = -dir;
    Vec3 error = hit.p_error;
    if (pbrt_projection) {
      // pbrt's bound for its own intersector, projected on the normal.
      Vec3 p0, p1, p2;
      scene.triangle(hit.prim, &p0, &p1, &p2);
      (void)p0;
      const float d = dot(abs(hit.ng), (abs(p0) + abs(p1) + abs(p2)) * (gamma(7) / 3));
      error = {d / 3, d / 3, d / 3};
    }
    const Vec3 o = offset_ray_origin(hit.p, error, hit.ng, dir, offset_scale);
    SurfaceHit again;
    ++tried;
    self_hits += scene.intersect({o, dir, kInf}, &again);
  }
  return double(self_hits) / std::max(tried, 1);
}

TEST(RayOffset, ErrorBoundPreventsSelfIntersection) {
  for (const Placement& p : kPlacements)
    for (bool axis_aligned : {true, false}) {
      auto scene = one_triangle(p, axis_aligned);
      const double with_bound = self_hit_fraction(*scene, p, 1.0f, false);
      const double without = self_hit_fraction(*scene, p, 0.0f, false);
      std::printf("%-17s %-11s self-hits: %.4f%% with the bound, %.2f%% without any offset\n", p.name,
                  axis_aligned ? "axis" : "tilted", 100 * with_bound, 100 * without);
      EXPECT_EQ(with_bound, 0.0) << p.name;
      EXPECT_GT(without, 0.01) << p.name << ": the test must be able to see self-hits";
    }
}

// pbrt's bound, projected on the normal, is exact for its own intersector but
// zero along y for a floor at y = 0; Embree still reports that floor at t ~ 0.
TEST(RayOffset, ProjectedBoundIsNotEnoughForEmbree) {
  const Placement floor{"floor_at_y0", 10, {-5, 0, 5}};
  auto scene = one_triangle(floor, true);
  const double projected = self_hit_fraction(*scene, floor, 1.0f, true);
  std::printf("floor at y = 0: %.2f%% self-hits with the projected bound\n", 100 * projected);
  EXPECT_GT(projected, 0.01);
}

// The offset must stay far below real geometric detail: two parallel sheets
// 1e-5 of their size apart are still told apart at every scale.
TEST(RayOffset, OffsetIsSmallerThanThinGaps) {
  for (float size : {1e-3f, 1.0f, 1e4f}) {
    const float gap = 1e-5f * size;
    char json[1024];
    std::snprintf(json, sizeof json, R"({"shapes": [
        {"quad": {"corner": [0, 0, 0], "edge_u": [%g, 0, 0], "edge_v": [0, 0, %g]}},
        {"quad": {"corner": [0, %g, 0], "edge_u": [%g, 0, 0], "edge_v": [0, 0, %g]}}]})",
                  size, -size, gap, size, -size);
    auto scene = build(scene_from_json(json));
    int reached = 0;
    for (int i = 0; i < 1000; ++i) {
      const float u = (i % 37 + 0.5f) / 37, v = (i / 37 % 27 + 0.5f) / 27;
      SurfaceHit lower;
      ASSERT_TRUE(scene->intersect({{u * size, -size, -v * size}, {0, 1, 0}, kInf}, &lower));
      SurfaceHit upper;
      const Vec3 dir = normalize(Vec3{0.3f, 1, -0.2f});
      if (scene->intersect(spawn_ray(lower, dir), &upper) && upper.p.y > 0.5f * gap) ++reached;
    }
    std::printf("sheets %g apart at size %g: %d/1000 rays reach the upper sheet\n", gap, size, reached);
    EXPECT_EQ(reached, 1000);
  }
}

// Shadow rays run to t = 1 at a light point that is pushed off the light's
// surface by its error bound. Without that push, rays find the light's own
// surface at t ~ 1 and call it an occluder; with it no margin is needed.
double false_occlusions(const Scene& scene, bool offset_target, float t_far) {
  int occluded = 0, total = 0;
  Sampler sampler(5, Stream::Test, 0, 0);
  for (int i = 0; i < 20000; ++i) {
    Sampler s = sampler.at_index(uint64_t(i));
    SurfaceHit floor;
    const Vec2f a = s.next_2d(), b = s.next_2d();
    if (!scene.intersect({{a.x * 1000 - 500, 100, a.y * 1000 - 500}, {0, -1, 0}, kInf}, &floor)) continue;
    const SurfaceHit light = scene.make_hit(GeometryType::Quads, 0, b.x, b.y, {}, {}, 0);
    const Vec3 target =
        offset_target ? offset_ray_origin(light.p, light.p_error, light.ng, floor.p - light.p) : light.p;
    Ray ray = spawn_shadow_ray(floor, target);
    ray.t_far = t_far;
    ++total;
    occluded += scene.occluded(ray);
  }
  return double(occluded) / total;
}

TEST(ShadowRays, OffsetLightPointNeedsNoMargin) {
  const std::string json = R"({"shapes": [
      {"quad": {"corner": [-0.3, 548.7, 0.2], "edge_u": [0, 0, 105.3], "edge_v": [-130.1, 0, 0]},
       "emission": {"radiance": [1, 1, 1]}},
      {"quad": {"corner": [-500, 0, 500], "edge_u": [1000, 0, 0], "edge_v": [0, 0, -1000]}}]})";
  auto scene = build(scene_from_json(json));
  const double offset = false_occlusions(*scene, true, 1.0f);
  const double raw = false_occlusions(*scene, false, 1.0f);
  const double beyond = false_occlusions(*scene, true, 1.0f + 1e-3f);
  std::printf("shadow rays falsely occluded by the light: %.3f%% to the offset point, %.2f%% to the raw point, "
              "%.1f%% when run 0.1%% past it\n",
              100 * offset, 100 * raw, 100 * beyond);
  EXPECT_EQ(offset, 0.0);
  EXPECT_GT(raw, 0.01);
  EXPECT_GT(beyond, 0.5);  // the light really is right behind the end point
}

// ... and an occluder 1e-3 of the way before the light still casts its shadow.
TEST(ShadowRays, StillSeeOccludersNearTheLight) {
  const std::string json = R"({"shapes": [
      {"quad": {"corner": [-50, 100, 50], "edge_u": [100, 0, 0], "edge_v": [0, 0, -100]},
       "emission": {"radiance": [1, 1, 1]}},
      {"quad": {"corner": [-60, 99.9, 60], "edge_u": [120, 0, 0], "edge_v": [0, 0, -120]}},
      {"quad": {"corner": [-500, 0, 500], "edge_u": [1000, 0, 0], "edge_v": [0, 0, -1000]}}]})";
  auto scene = build(scene_from_json(json));
  SurfaceHit floor;
  ASSERT_TRUE(scene->intersect({{1, 50, 2}, {0, -1, 0}, kInf}, &floor));
  const SurfaceHit light = scene->make_hit(GeometryType::Quads, 0, 0.5f, 0.5f, {}, {}, 0);
  const Vec3 target = offset_ray_origin(light.p, light.p_error, light.ng, floor.p - light.p);
  EXPECT_TRUE(scene->occluded(spawn_shadow_ray(floor, target)));
}

}  // namespace
}  // namespace snell::test
