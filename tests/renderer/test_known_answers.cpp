// Scenes with a known exact answer, for every integrator.
#include <gtest/gtest.h>

#include <cmath>

#include "fresnel_reference.h"
#include "support.h"

namespace snell::test {
namespace {

// A camera at the centre of a closed diffuse sphere of albedo a that emits
// Le = 1 from its inside: every path sees L = sum_k a^k = 1 / (1 - a).
std::string furnace_scene(double albedo) {
  char json[1024];
  std::snprintf(json, sizeof json, R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 60, "width": 24, "height": 24},
    "shapes": [{"sphere": {"radius": 1},
                "material": {"diffuse": {"reflectance": [%g, %g, %g]}},
                "emission": {"radiance": [1, 1, 1], "two_sided": true}}]})",
                albedo, albedo, albedo);
  return json;
}

// A camera inside a diffuse sphere (Kd = 0.5) with a point light of
// intensity pi at the centre sees L = 1 (pbrt-v4's analytic test): direct
// light is (Kd / pi) * pi = 0.5 and each further bounce halves it.
std::string point_in_sphere_scene() {
  return R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 60, "width": 24, "height": 24},
    "shapes": [{"sphere": {"radius": 1}, "material": {"diffuse": {"reflectance": [0.5, 0.5, 0.5]}}}],
    "lights": [{"point": {"position": [0, 0, 0], "intensity": [3.14159265, 3.14159265, 3.14159265]}}]})";
}

struct Case {
  std::string label;
  std::string integrator;
  uint64_t samples;
  std::vector<std::pair<std::string, std::string>> params;
};

// Deep enough that truncation is far below the noise: a^200 < 1e-19.
// Every way the photon mapper can split the light: NEE with MIS (default),
// photons for direct light too, and final gather.
const std::vector<Case> kIntegrators = {
    {"pt", "pt", 64, {{"max_depth", "200"}, {"rr_depth", "5"}}},
    {"pm", "pm", 32, {{"max_depth", "200"}, {"photons_per_pass", "20000"}}},
    {"pm_photons_only", "pm", 32, {{"max_depth", "200"}, {"photons_per_pass", "20000"}, {"nee", "false"}}},
    {"pm_final_gather", "pm", 32, {{"max_depth", "200"}, {"photons_per_pass", "20000"}, {"final_gather", "true"}}},
};

// Tolerance: 4 standard errors of the image mean (a correct renderer fails one
// run in ~16000), estimated from 16 independent batches because photon
// mapping correlates the pixels of a pass; plus 0.5% for the photon mapper's
// kernel bias on the sphere, zero in exact arithmetic (a cap within chord r
// has area pi r^2) but not at the edge of the normal filter.
void expect_radiance(const Case& c, const std::string& json, double expected, double bias_allowance) {
  auto scene = build(scene_from_json(json));
  const BatchedRegions r = render_batched(scene, c.integrator, c.params, 16, uint32_t(c.samples / 16), 1, 1);
  const RegionMean m = r.regions[0];
  const double tolerance = 4 * m.standard_error + bias_allowance * expected;
  std::printf("%s: mean %.5f expected %.5f (standard error %.5f, tolerance %.5f)\n", c.label.c_str(), m.mean,
              expected, m.standard_error, tolerance);
  EXPECT_NEAR(m.mean, expected, tolerance) << c.label;
  EXPECT_EQ(r.record.nonfinite_samples(), 0u);
}

class KnownAnswer : public ::testing::TestWithParam<Case> {};

TEST_P(KnownAnswer, FurnaceHalf) {
  expect_radiance(GetParam(), furnace_scene(0.5), 2.0, GetParam().integrator == "pm" ? 0.005 : 0.0);
}
TEST_P(KnownAnswer, FurnaceEightTenths) {
  expect_radiance(GetParam(), furnace_scene(0.8), 5.0, GetParam().integrator == "pm" ? 0.005 : 0.0);
}
TEST_P(KnownAnswer, PointLightInSphere) {
  expect_radiance(GetParam(), point_in_sphere_scene(), 1.0, GetParam().integrator == "pm" ? 0.005 : 0.0);
}

INSTANTIATE_TEST_SUITE_P(Integrators, KnownAnswer, ::testing::ValuesIn(kIntegrators),
                         [](const auto& info) { return info.param.label; });

// The camera is under a flat water surface (IOR 1.33) looking up at a constant
// sky of radiance L; a black floor below absorbs the reflected branch. Inside
// Snell's window each pixel sees L T (1.33)^2, T the Fresnel transmittance at
// its angle: radiance grows by eta^2 entering the denser medium (Veach §5.2).
// Without the scaling the path tracer sees only L T.
class TransmittedRadiance : public ::testing::TestWithParam<bool> {};

TEST_P(TransmittedRadiance, MatchesFresnelTimesEtaSquared) {
  const bool scaling = GetParam();
  const double sky = 0.75, eta = 1.33;
  const int size = 16;
  const std::string json = R"({
    "camera": {"position": [0, -1, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov_deg": 60, "width": 16, "height": 16},
    "shapes": [
      {"quad": {"corner": [-50, 0, 50], "edge_u": [100, 0, 0], "edge_v": [0, 0, -100]},
       "material": {"dielectric": {"ior": 1.33, "exterior_ior": 1.0}}},
      {"quad": {"corner": [-50, -2, -50], "edge_u": [100, 0, 0], "edge_v": [0, 0, 100]},
       "material": {"diffuse": {"reflectance": [0, 0, 0]}}}],
    "lights": [{"environment": {"radiance": [0.75, 0.75, 0.75]}}]})";
  auto scene = build(scene_from_json(json));
  const RenderResult r = render(scene, "pt", 64, {{"eta_scaling", scaling ? "true" : "false"}});
  // Expected value of each pixel: the mean of L T(theta) eta^2 over its area,
  // integrated on a 16x16 sub-grid (T varies smoothly; the grid error is < 1e-5).
  // T comes from the independent angle-form reference (fresnel_reference.h),
  // not from the renderer's fresnel_dielectric; the two differ by < 1e-6 in
  // double against float (test_fresnel.cpp), far below the tolerance here.
  const double half = std::tan(30.0 * M_PI / 180.0);
  double worst = 0;
  for (int py = 0; py < size; ++py)
    for (int px = 0; px < size; ++px) {
      double expected = 0;
      for (int j = 0; j < 16; ++j)
        for (int i = 0; i < 16; ++i) {
          const double sx = (2.0 * (px + (i + 0.5) / 16) / size - 1) * half;
          const double sy = (1 - 2.0 * (py + (j + 0.5) / 16) / size) * half;
          const double cos_theta = 1.0 / std::sqrt(1 + sx * sx + sy * sy);
          const double t = 1.0 - fresnel_angle_form(cos_theta, eta, 1.0);
          expected += sky * t * (scaling ? eta * eta : 1.0) / 256.0;
        }
      const double got = r.stats.rgb[3 * (size_t(py) * size + px)];
      worst = std::max(worst, std::fabs(got - expected) / expected);
    }
  // The refracted branch is traced deterministically (splitting), so the only
  // noise is the pixel jitter over a smooth T: 64 jittered samples per pixel
  // put the mean within 0.2% of the pixel average.
  std::printf("eta_scaling=%d: worst relative error %.2e\n", scaling, worst);
  EXPECT_LT(worst, 2e-3);
}

INSTANTIATE_TEST_SUITE_P(EtaScaling, TransmittedRadiance, ::testing::Bool(),
                         [](const auto& info) { return info.param ? "on" : "off"; });

}  // namespace
}  // namespace snell::test
