// Numerical stability at the extremes. Each test prints what it measured.
#include <gtest/gtest.h>

#include <cmath>

#include "core/sampler.h"
#include "support.h"

namespace snell::test {
namespace {

// Region means of two renders agree within 4.5 combined standard errors (from
// 16 independent batches; 12 regions per comparison keep the family-wise false
// failure rate below 1e-4), plus `slack` of the mean.
double expect_same_image(const BatchedRegions& a, const BatchedRegions& b, const std::string& what,
                         double slack = 0.0) {
  double worst = 0;
  for (size_t i = 0; i < a.regions.size(); ++i) {
    const double se = std::hypot(a.regions[i].standard_error, b.regions[i].standard_error);
    const double diff = std::fabs(a.regions[i].mean - b.regions[i].mean);
    worst = std::max(worst, se > 0 ? diff / se : 0.0);
    EXPECT_LE(diff, 4.5 * se + slack * a.regions[i].mean + 1e-12) << what << " region " << i;
  }
  std::printf("%s: worst region differs by %.2f standard errors\n", what.c_str(), worst);
  return worst;
}

BatchedRegions regions(const v1::Scene& scene, const std::string& integrator = "pt", uint32_t spp = 4) {
  return render_batched(build(scene), integrator, {}, 16, spp, 4, 3);
}

// Self-intersection avoidance scales with the scene: no absolute epsilon.
class ScaleInvariance : public ::testing::TestWithParam<std::tuple<std::string, float>> {};

TEST_P(ScaleInvariance, SameImageAtAnyScale) {
  const auto& [name, s] = GetParam();
  const v1::Scene base = example_scene(name, 48, 36);
  v1::Scene scaled = base;
  scale_scene(scaled, s);
  expect_same_image(regions(base), regions(scaled), name + " scaled by " + std::to_string(s));
}

INSTANTIATE_TEST_SUITE_P(Scenes, ScaleInvariance,
                         ::testing::Combine(::testing::Values("cornell", "underwater"), ::testing::Values(1e-3f, 1e4f)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + (std::get<1>(info.param) < 1 ? "_milli" : "_ten_thousand");
                         });

v1::Scene without_water(v1::Scene scene) {
  auto* shapes = scene.mutable_shapes();
  for (int i = 0; i < shapes->size(); ++i)
    if ((*shapes)[i].material().has_dielectric()) {
      shapes->DeleteSubrange(i, 1);
      break;
    }
  return scene;
}

void set_water_ior(v1::Scene& scene, float ior) {
  for (auto& shape : *scene.mutable_shapes())
    if (shape.material().has_dielectric()) shape.mutable_material()->mutable_dielectric()->set_ior(ior);
}

TEST(IorExtremes, NearlyOneIsInvisible) {
  v1::Scene scene = example_scene("underwater", 48, 36);
  set_water_ior(scene, 1.0f + 1e-4f);
  // Without the interface the light reaches the floor by NEE; with it only by
  // BSDF sampling, which is noisier: more samples for that side.
  const BatchedRegions with = render_batched(build(scene), "pt", {}, 16, 32, 4, 3);
  const BatchedRegions without = render_batched(build(without_water(scene)), "pt", {}, 16, 4, 4, 3);
  EXPECT_EQ(with.record.nonfinite_samples(), 0u);
  // Slack 0.1%: the interface still reflects F(1.0001) ~ 1e-9 and scales by (1.0001)^2.
  expect_same_image(with, without, "ior 1.0001 vs no interface", 1e-3);
}

TEST(IorExtremes, TenIsFinite) {
  v1::Scene scene = example_scene("underwater", 48, 36);
  set_water_ior(scene, 10.0f);
  const RenderResult r = render(build(scene), "pt", 16);
  EXPECT_EQ(r.record.nonfinite_samples(), 0u);
  const RegionMean m = image_mean(r.stats);
  std::printf("ior 10: image mean %.5f, %llu non-finite samples\n", m.mean,
              (unsigned long long)r.record.nonfinite_samples());
  EXPECT_TRUE(std::isfinite(m.mean));
  EXPECT_GT(m.mean, 0.0);
  const RenderResult p = render(build(scene), "pm", 2, {{"photons_per_pass", "20000"}});
  EXPECT_EQ(p.record.nonfinite_samples(), 0u);
  EXPECT_TRUE(std::isfinite(image_mean(p.stats).mean));
}

void expect_all_finite(const RenderResult& r, const std::string& what) {
  EXPECT_EQ(r.record.nonfinite_samples(), 0u) << what;
  size_t bad = 0;
  for (float v : r.stats.rgb) bad += !std::isfinite(v) || v < 0;
  EXPECT_EQ(bad, 0u) << what;
  std::printf("%s: mean %.5f, %llu non-finite samples\n", what.c_str(), image_mean(r.stats).mean,
              (unsigned long long)r.record.nonfinite_samples());
}

// The camera sits 1e-3 above planes a kilometre long and looks along them, so
// rays meet them with cos(theta) down to ~1e-6.
TEST(GeometricExtremes, GrazingIncidence) {
  for (const char* material : {R"({"diffuse": {}})", R"({"rough_conductor": {"roughness": 0.05}})",
                               R"({"conductor": {}})", R"({"dielectric": {"ior": 1.5}})"}) {
    const std::string json = std::string(R"({
      "camera": {"position": [0, 0.001, 0], "look_at": [0, 0, -1000], "fov_deg": 0.2, "width": 16, "height": 16},
      "shapes": [{"quad": {"corner": [-1000, 0, 0], "edge_u": [2000, 0, 0], "edge_v": [0, 0, -2000]},
                  "material": )") + material + R"(}],
      "lights": [{"environment": {"radiance": [1, 1, 1]}}]})";
    const v1::Scene scene = scene_from_json(json);
    expect_all_finite(render(build(scene), "pt", 8), std::string("pt grazing ") + material);
    expect_all_finite(render(build(scene), "pm", 2, {{"photons_per_pass", "2000"}}),
                      std::string("pm grazing ") + material);
  }
}

// Zero-area triangles (a repeated vertex, collinear vertices) and zero-area
// lights are dropped at load; nothing divides by their area.
TEST(GeometricExtremes, DegenerateTrianglesAndZeroAreaLights) {
  const std::string json = R"({
    "camera": {"position": [0, 1, 4], "look_at": [0, 0.5, 0], "width": 24, "height": 24},
    "shapes": [
      {"mesh": {"positions": [-1, 0, -1, 1, 0, -1, 1, 0, 1, -1, 0, 1, 0, 0, 0, 2, 0, 0],
                "indices": [0, 2, 1, 0, 3, 2, 0, 0, 1, 0, 4, 2]}},
      {"mesh": {"positions": [0, 1, 0, 1, 1, 0, 2, 1, 0], "indices": [0, 1, 2]},
       "emission": {"radiance": [5, 5, 5]}},
      {"quad": {"corner": [0, 2, 0], "edge_u": [1, 0, 0], "edge_v": [2, 0, 0]}, "emission": {"radiance": [5, 5, 5]}},
      {"sphere": {"center": [0, 3, 0], "radius": 0.5}, "emission": {"radiance": [2, 2, 2]}}]})";
  const v1::Scene scene = scene_from_json(json);
  auto built = build(scene);
  const auto& report = build_report(*built);
  std::printf("degenerate primitives dropped: %llu, area lights kept: %llu\n",
              (unsigned long long)report.degenerate_primitives(), (unsigned long long)report.area_lights());
  EXPECT_EQ(report.degenerate_primitives(), 4u);  // two in the floor, the light triangle, the light quad
  EXPECT_EQ(report.area_lights(), 1u);            // the sphere
  expect_all_finite(render(built, "pt", 8), "pt degenerate");
  expect_all_finite(render(built, "pm", 2, {{"photons_per_pass", "5000"}}), "pm degenerate");
}

void scale_emission(v1::Scene& scene, float factor) {
  for (auto& shape : *scene.mutable_shapes())
    if (shape.has_emission())
      for (float& v : *shape.mutable_emission()->mutable_radiance()) v *= factor;
}

// Every sampling decision (Russian roulette included) depends on throughput,
// never on radiance, so the paths are the same and the image scales exactly,
// up to float rounding of the products.
TEST(RadianceExtremes, ImageScalesWithTheLight) {
  for (const char* integrator : {"pt", "pm"}) {
    const v1::Scene base = example_scene("cornell", 32, 32);
    const uint64_t samples = std::string(integrator) == "pt" ? 4 : 2;
    const std::vector<std::pair<std::string, std::string>> params =
        std::string(integrator) == "pm" ? std::vector<std::pair<std::string, std::string>>{{"photons_per_pass", "20000"}}
                                        : std::vector<std::pair<std::string, std::string>>{};
    const RenderResult one = render(build(base), integrator, samples, params);
    for (float factor : {1e-6f, 1e6f}) {
      v1::Scene scene = base;
      scale_emission(scene, factor);
      const RenderResult r = render(build(scene), integrator, samples, params);
      double worst = 0;
      for (size_t i = 0; i < one.stats.rgb.size(); ++i) {
        if (one.stats.rgb[i] <= 0) continue;
        worst = std::max(worst, std::fabs(r.stats.rgb[i] / factor / one.stats.rgb[i] - 1.0));
      }
      std::printf("%s light x %g: worst relative deviation from the scaled image %.2e\n", integrator, factor, worst);
      // Float products of the radiance with ~10 throughput factors: a few ulps.
      EXPECT_LT(worst, 1e-5);
      EXPECT_EQ(r.record.nonfinite_samples(), 0u);
    }
  }
}

// A pixel accumulated over 10^7 samples keeps its mean: sums are double. The
// sky is 0.7 everywhere, so every sample is the float 0.7f; a float
// accumulator would be off by ~1e-2 at this count, double by ~1e-16.
TEST(LongRuns, TenMillionSamplesKeepTheMean) {
  const std::string json = R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 10, "width": 1, "height": 1},
    "shapes": [{"sphere": {"center": [0, 0, 50], "radius": 1}}],
    "lights": [{"environment": {"radiance": [0.7, 0.7, 0.7]}}]})";
  auto scene = build(scene_from_json(json));
  const uint64_t n = 10'000'000;
  const RenderResult r = render(scene, "pt", n, {}, 1, 1);
  const double mean = r.image.sum()[0] / double(r.image.samples()[0]);
  const double exact = double(0.7f);
  float float_sum = 0;
  for (uint64_t i = 0; i < n; ++i) float_sum += 0.7f;
  std::printf("10^7 samples: double mean error %.3e, float accumulator error %.3e\n", std::fabs(mean / exact - 1),
              std::fabs(double(float_sum) / double(n) / exact - 1));
  EXPECT_EQ(r.image.samples()[0], n);
  EXPECT_LT(std::fabs(mean / exact - 1), 1e-12);
  EXPECT_GT(std::fabs(double(float_sum) / double(n) / exact - 1), 1e-3);  // why the sums are double
}

// The same for samples that differ: TileBuffer's double sums against a long
// double reference over 10^7 values spread over six decades.
TEST(LongRuns, VaryingSamplesKeepTheMean) {
  TileBuffer buffer({0, 0, 1, 1});
  Sampler sampler(3, Stream::Test, 0, 0);
  long double reference = 0;
  const uint64_t n = 10'000'000;
  for (uint64_t i = 0; i < n; ++i) {
    const float v = std::pow(10.0f, 6.0f * sampler.at_index(i).next_1d() - 3.0f);
    buffer.add(0, 0, v, v, v);
    reference += v;
  }
  const long double exact = reference / n;
  const double error = std::fabs(double((buffer.sum()[0] / double(n) - exact) / exact));
  std::printf("10^7 varying samples: relative error of the mean %.3e\n", error);
  EXPECT_LT(error, 1e-10);
}

}  // namespace
}  // namespace snell::test
