// The photon mapper's pieces: deterministic maps, the radius schedule, the
// density estimate, and that nothing of it is built for a path-traced job.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include <tbb/task_arena.h>

#include "integrators/photon.h"
#include "support.h"

namespace snell::test {
namespace {

bool same_photons(const PhotonMap& a, const PhotonMap& b) {
  return a.photons().size() == b.photons().size() &&
         std::memcmp(a.photons().data(), b.photons().data(), a.photons().size() * sizeof(Photon)) == 0;
}

std::unique_ptr<PhotonMap> build_in_arena(const Scene& scene, const PhotonTraceOptions& o, int threads) {
  std::unique_ptr<PhotonMap> map;
  tbb::task_arena(threads).execute([&] { map = PhotonMap::build(scene, o); });
  return map;
}

// The map of pass k depends only on (scene, seed, k): any worker rebuilds it.
TEST(PhotonMap, PassIsDeterministicAcrossBuildsAndThreads) {
  auto scene = build(example_scene("glass", 32, 24));
  PhotonTraceOptions o;
  o.seed = 9;
  o.pass = 3;
  o.photons = 30000;
  const auto a = build_in_arena(*scene, o, 2);
  const auto b = build_in_arena(*scene, o, 2);
  const auto c = build_in_arena(*scene, o, 1);
  std::printf("pass 3: %zu photons stored from %llu emitted, %zu bytes\n", a->photons().size(),
              (unsigned long long)a->emitted(), a->bytes());
  EXPECT_GT(a->photons().size(), 1000u);
  EXPECT_TRUE(same_photons(*a, *b));
  EXPECT_TRUE(same_photons(*a, *c)) << "one thread and two threads differ";
  o.pass = 4;
  EXPECT_FALSE(same_photons(*a, *build_in_arena(*scene, o, 2)));
}

TEST(PhotonMap, NotBuiltForPathTracing) {
  auto scene = build(example_scene("cornell", 16, 16));
  const RenderResult pt = render(scene, "pt", 2);
  EXPECT_EQ(pt.record.photon_maps_built(), 0u);
  EXPECT_EQ(pt.record.photon_map_bytes(), 0u);
  EXPECT_EQ(pt.record.photons_emitted(), 0u);
  const RenderResult pm = render(scene, "pm", 3, {{"photons_per_pass", "7000"}});
  std::printf("pm: %llu maps, %llu photons emitted, %llu stored, %llu bytes, build %.3fs, gather %.3fs\n",
              (unsigned long long)pm.record.photon_maps_built(), (unsigned long long)pm.record.photons_emitted(),
              (unsigned long long)pm.record.photons_stored(), (unsigned long long)pm.record.photon_map_bytes(),
              pm.record.photon_build_seconds(), pm.record.gather_seconds());
  EXPECT_EQ(pm.record.photon_maps_built(), 3u);  // one per pass, shared by every tile
  EXPECT_EQ(pm.record.photons_emitted(), 3u * 7000u);
  EXPECT_GT(pm.record.photon_map_bytes(), 0u);
  EXPECT_GT(pm.record.photon_build_seconds(), 0.0);
}

TEST(PhotonMapper, RadiusShrinksAsKnausZwicker) {
  auto scene = build(example_scene("cornell", 16, 16));
  auto renderer = Renderer::create(scene, integrator_from_params("pm", {{"radius", "2"}, {"alpha", "0.5"}}));
  auto& pm = dynamic_cast<PhotonMapper&>(*renderer);
  double product = 1;
  for (uint32_t k = 0; k < 2000; ++k) {
    EXPECT_NEAR(pm.radius(k), 2.0 * std::sqrt(product), 1e-5 * 2.0 * std::sqrt(product)) << "pass " << k;
    product *= (k + 1 + 0.5) / (k + 2);  // r_{k+1}^2 / r_k^2 = (k + alpha) / (k + 1), 1-based
  }
}

// The schedule converges (photon.h, Convergence): the radius goes to 0 as
// k^((alpha - 1) / 2), so the kernel's blur does, while the photons a lookup
// finds over k passes, proportional to sum_i r_i^2, grow as k^alpha, so the
// variance of the running mean goes to 0 too. Read off the renderer's own
// radii at passes 10^3 and 10^5: the radius's rate within 1% of its exponent
// (its asymptotic form holds to O(1/k)), the photons' within 2% (the sum's
// constant term is O(k^-alpha) of it: 1.1% at alpha 0.5).
TEST(PhotonMapper, ScheduleConverges) {
  auto scene = build(example_scene("cornell", 16, 16));
  for (const char* alpha : {"0.5", "0.6667", "0.9"}) {
    auto renderer = Renderer::create(scene, integrator_from_params("pm", {{"radius", "1"}, {"alpha", alpha}}));
    auto& pm = dynamic_cast<PhotonMapper&>(*renderer);
    const double a = std::stod(alpha);
    const uint32_t k1 = 1000, k2 = 100000;
    const double radius_rate = std::log(pm.radius(k2) / pm.radius(k1)) / std::log(double(k2) / k1);
    double found1 = 0, found2 = 0;
    for (uint32_t k = 0; k < k2; ++k) (k < k1 ? found1 : found2) += double(pm.radius(k)) * pm.radius(k);
    found2 += found1;
    const double found_rate = std::log(found2 / found1) / std::log(double(k2) / k1);
    std::printf("alpha %s: r_k ~ k^%.4f (expected %.4f), photons found ~ k^%.4f (expected %.4f)\n", alpha,
                radius_rate, (a - 1) / 2, found_rate, a);
    EXPECT_NEAR(radius_rate, (a - 1) / 2, 0.01 * std::fabs(a - 1) / 2);
    EXPECT_LT(radius_rate, 0);  // the blur vanishes
    EXPECT_NEAR(found_rate, a, 0.02 * a);
    EXPECT_GT(found_rate, 0);  // and the photons per lookup grow without bound
  }
}

// Half the diagonal of the bounding box of a scene's inline geometry, read
// from the scene description by the test (not from Scene::radius()).
double bounding_radius(const v1::Scene& scene) {
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  auto add = [&](double x, double y, double z) {
    const double p[3] = {x, y, z};
    for (int i = 0; i < 3; ++i) lo[i] = std::min(lo[i], p[i]), hi[i] = std::max(hi[i], p[i]);
  };
  for (const auto& shape : scene.shapes()) {
    EXPECT_FALSE(shape.has_transform()) << "bounding_radius reads untransformed geometry only";
    if (shape.has_mesh())
      for (int i = 0; i + 2 < shape.mesh().positions_size(); i += 3)
        add(shape.mesh().positions(i), shape.mesh().positions(i + 1), shape.mesh().positions(i + 2));
    if (shape.has_quad()) {
      const auto& q = shape.quad();
      for (int u = 0; u < 2; ++u)
        for (int v = 0; v < 2; ++v)
          add(q.corner(0) + u * q.edge_u(0) + v * q.edge_v(0), q.corner(1) + u * q.edge_u(1) + v * q.edge_v(1),
              q.corner(2) + u * q.edge_u(2) + v * q.edge_v(2));
    }
    if (shape.has_sphere()) {
      const auto& c = shape.sphere().center();
      const double r = shape.sphere().radius();
      add(c[0] - r, c[1] - r, c[2] - r);
      add(c[0] + r, c[1] + r, c[2] + r);
    }
  }
  return 0.5 * std::sqrt((hi[0] - lo[0]) * (hi[0] - lo[0]) + (hi[1] - lo[1]) * (hi[1] - lo[1]) +
                         (hi[2] - lo[2]) * (hi[2] - lo[2]));
}

// With no radius given, pass 1's radius follows the scene's size and nothing
// else: the same fraction of the bounding sphere's radius (computed here from
// the geometry) for scenes of different sizes and shapes, and for a scene
// scaled by 1e3. The fraction, 2%, is Snell's choice (photon.cpp; Knaus and
// Zwicker leave r_1 to the user), not a derived value: the test pins it so
// that a change is deliberate. Float rounding of the bounds and the product:
// 1e-6 relative.
TEST(PhotonMapper, AutomaticRadiusIsTwoPercentOfTheScene) {
  v1::Scene big_cornell = example_scene("cornell", 16, 16);
  scale_scene(big_cornell, 1e3f);
  const std::vector<std::pair<std::string, v1::Scene>> scenes = {
      {"cornell", example_scene("cornell", 16, 16)},
      {"cornell x 1e3", big_cornell},
      {"underwater", example_scene("underwater", 16, 16)},
      {"sphere and floor", scene_from_json(R"({"camera": {"width": 16, "height": 16}, "shapes": [
           {"sphere": {"center": [3, 1, 0], "radius": 2}},
           {"quad": {"corner": [-5, -1, 5], "edge_u": [10, 0, 0], "edge_v": [0, 0, -10]}}]})")},
  };
  for (const auto& [name, desc] : scenes) {
    auto renderer = Renderer::create(build(desc), integrator_from_params("pm", {}));
    const double r = dynamic_cast<PhotonMapper&>(*renderer).radius(0), bound = bounding_radius(desc);
    std::printf("%s: bounding radius %.6g, automatic r_1 %.6g = %.6f of it\n", name.c_str(), bound, r, r / bound);
    EXPECT_NEAR(r / bound, 0.02, 0.02 * 1e-6) << name;
  }
}

// A floor with photons of known flux density: the estimate is albedo / pi
// times the irradiance, whatever the kernel, and photons on a surface facing
// another way (a wall at a corner, a tilt past 37 degrees) do not count.
TEST(PhotonDensity, KernelIsNormalisedAndNormalsFilter) {
  auto scene = build(scene_from_json(R"({"shapes": [
      {"quad": {"corner": [-1, 0, 1], "edge_u": [2, 0, 0], "edge_v": [0, 0, -2]},
       "material": {"diffuse": {"reflectance": [0.5, 0.5, 0.5]}}}]})"));
  SurfaceHit hit;
  ASSERT_TRUE(scene->intersect({{0.01f, 1, 0.02f}, {0, -1, 0}, kInf}, &hit));
  const ShadingPoint sp = shading_point(hit, {0, 1, 0});
  const Material& material = scene->material_of(hit);
  // A regular grid of photons, 1e4 per unit area, each of flux 1, from above.
  auto grid = [](Vec3 normal) {
    std::vector<Photon> photons;
    for (int i = 0; i < 400; ++i)
      for (int j = 0; j < 400; ++j)
        photons.push_back({{-0.2f + (i + 0.5f) * 0.001f, 0, -0.2f + (j + 0.5f) * 0.001f},
                           normalize(Vec3{0.3f, 1, 0.1f}), normal, Rgb(1)});
    return photons;
  };
  const float radius = 0.05f;
  // Irradiance E = 1e6 photons per m^2 ... here per unit area, divided by emitted = 1.
  const double expected = 0.5 / kPi * 1e6;
  const Rgb flat = photon_density_estimate(hit, sp, material, *PhotonMap::from_photons(grid({0, 1, 0}), 1), radius);
  std::printf("density estimate %.1f, expected %.1f\n", flat.r, expected);
  EXPECT_NEAR(flat.r, expected, 0.01 * expected);  // the grid discretises the kernel to < 1%
  const Vec3 tilted30 = normalize(Vec3{0, 1, std::tan(30.0f * kPi / 180)});
  const Vec3 tilted45 = normalize(Vec3{0, 1, 1});
  EXPECT_GT(photon_density_estimate(hit, sp, material, *PhotonMap::from_photons(grid(tilted30), 1), radius).r, 0);
  EXPECT_EQ(photon_density_estimate(hit, sp, material, *PhotonMap::from_photons(grid(tilted45), 1), radius).r, 0);
  EXPECT_EQ(photon_density_estimate(hit, sp, material, *PhotonMap::from_photons(grid({1, 0, 0}), 1), radius).r, 0);
  EXPECT_EQ(photon_density_estimate(hit, sp, material, *PhotonMap::from_photons(grid({0, -1, 0}), 1), radius).r, 0);
}

}  // namespace
}  // namespace snell::test
