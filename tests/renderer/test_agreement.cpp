// Path tracing and photon mapping of the same scene agree: the test that
// matters most. It holds only because the path tracer scales radiance by
// (eta_t/eta_i)^2 at refraction and the photon mapper does not; with the
// scaling off, the path tracer must disagree by that factor.
#include <gtest/gtest.h>

#include <cmath>

#include "support.h"

namespace snell::test {
namespace {

constexpr int kGridX = 4, kGridY = 3;

struct Scenario {
  std::string scene;
  int width, height;
  int pt_batches;
  uint32_t pt_spp_per_batch;
  int pm_batches;
  uint32_t pm_passes_per_batch;
  uint32_t photons;
  double eta_off_factor;  // expected PT(no eta^2) / PM on regions lit through the water; 0: not checked
  bool diffuse_blob = false;  // the glass scene's blob made diffuse: shading normals on a photon surface
  std::string json;           // a scene of its own instead of an example
};

// Every light type at once, so photons are emitted from an environment, a
// point light and an area light in proportion to their power, and NEE picks
// among them the same way.
const char* kAllLights = R"({
  "camera": {"position": [0, 1.6, 4.5], "look_at": [0, 0.5, 0], "fov_deg": 45, "width": 48, "height": 36},
  "shapes": [
    {"quad": {"corner": [-3, 0, 3], "edge_u": [6, 0, 0], "edge_v": [0, 0, -6]},
     "material": {"diffuse": {"reflectance": [0.6, 0.6, 0.6]}}},
    {"sphere": {"center": [-0.6, 0.5, 0], "radius": 0.5}, "material": {"diffuse": {"reflectance": [0.8, 0.3, 0.2]}}},
    {"sphere": {"center": [0.7, 0.4, 0.4], "radius": 0.4}, "material": {"rough_conductor": {"roughness": 0.3}}},
    {"quad": {"corner": [-3, 0, -1.5], "edge_u": [6, 0, 0], "edge_v": [0, 2.5, 0]},
     "material": {"diffuse": {"reflectance": [0.5, 0.6, 0.7]}}},
    {"quad": {"corner": [1, 2.2, -0.5], "edge_u": [0, 0, 1], "edge_v": [1, 0, 0]}, "emission": {"radiance": [4, 4, 4]}}],
  "lights": [{"point": {"position": [-1, 2.5, 1.5], "intensity": [3, 3, 3]}},
             {"environment": {"radiance": [0.25, 0.3, 0.4]}}]})";

v1::Scene scenario_scene(const Scenario& s) {
  if (!s.json.empty()) return scene_from_json(s.json);
  v1::Scene scene = example_scene(s.scene, s.width, s.height);
  if (s.diffuse_blob)
    for (auto& shape : *scene.mutable_shapes())
      if (shape.has_mesh()) shape.mutable_material()->mutable_diffuse()->add_reflectance(0.7f),
                            shape.mutable_material()->mutable_diffuse()->add_reflectance(0.7f),
                            shape.mutable_material()->mutable_diffuse()->add_reflectance(0.7f);
  return scene;
}

// Deep paths so that truncation differs negligibly between the integrators.
const std::vector<std::pair<std::string, std::string>> kPtParams = {{"max_depth", "64"}};
std::vector<std::pair<std::string, std::string>> pm_params(uint32_t photons) {
  return {{"max_depth", "64"}, {"photons_per_pass", std::to_string(photons)}};
}

struct Comparison {
  BatchedRegions pt, pm;
};

Comparison render_both(const Scenario& s) {
  auto scene = build(scenario_scene(s));
  Comparison c;
  c.pt = render_batched(scene, "pt", kPtParams, s.pt_batches, s.pt_spp_per_batch, kGridX, kGridY);
  c.pm = render_batched(scene, "pm", pm_params(s.photons), s.pm_batches, s.pm_passes_per_batch, kGridX, kGridY);
  return c;
}

// Regions dark in both images carry no information about the factor.
bool is_lit(const BatchedRegions& image, size_t region) {
  double brightest = 0;
  for (const auto& r : image.regions) brightest = std::max(brightest, r.mean);
  return image.regions[region].mean > 0.05 * brightest;
}

// The agreement criterion. k = 4.5 combined standard errors: with 6 scenes x
// 12 regions = 72 comparisons, a correct pair of integrators fails the suite
// with probability below 72 * 7e-6 = 5e-4 (normal tails; batch means of 24+
// batches are close to normal). On top, 3% of the region mean for the photon
// mapper's kernel bias, which shrinks with the radius (alpha = 2/3) but is
// first order at shadow edges and corners inside a region.
constexpr double kSigmas = 4.5;
constexpr double kBiasAllowance = 0.03;

void expect_agreement(const Scenario& s, const BatchedRegions& pt, const BatchedRegions& pm) {
  int compared = 0;
  double worst = 0;
  for (size_t i = 0; i < pt.regions.size(); ++i) {
    const RegionMean a = pt.regions[i], b = pm.regions[i];
    const double combined = std::sqrt(a.standard_error * a.standard_error + b.standard_error * b.standard_error);
    const double tolerance = kSigmas * combined + kBiasAllowance * 0.5 * (a.mean + b.mean);
    const double z = combined > 0 ? std::fabs(a.mean - b.mean) / combined : 0;
    worst = std::max(worst, z);
    ++compared;
    std::printf("%s region %2zu: pt %.5f +- %.5f  pm %.5f +- %.5f  (%.1f sigma, ratio %.4f)\n", s.scene.c_str(), i,
                a.mean, a.standard_error, b.mean, b.standard_error, z, b.mean > 0 ? a.mean / b.mean : 0.0);
    EXPECT_NEAR(a.mean, b.mean, tolerance) << s.scene << " region " << i;
  }
  std::printf("%s: %d regions compared, worst %.2f sigma\n", s.scene.c_str(), compared, worst);
}

// The factor is exact for every path: the light and the camera are on
// opposite sides of the water, so each path crosses it an odd number of times.
// The tolerance is the photon mapper's: 4.5 of its standard errors plus the
// same 3% bias allowance.
void expect_eta_disagreement(const Scenario& s, const BatchedRegions& pt_off, const BatchedRegions& pm) {
  int lit = 0;
  for (size_t i = 0; i < pm.regions.size(); ++i) {
    if (!is_lit(pm, i)) continue;
    ++lit;
    const double ratio = pt_off.regions[i].mean / pm.regions[i].mean;
    const double rel_error = std::sqrt(std::pow(pm.regions[i].standard_error / pm.regions[i].mean, 2) +
                                       std::pow(pt_off.regions[i].standard_error / pt_off.regions[i].mean, 2));
    const double tolerance = s.eta_off_factor * (kSigmas * rel_error + kBiasAllowance);
    std::printf("%s region %2zu: pt without eta^2 / pm = %.4f (expected %.4f +- %.4f)\n", s.scene.c_str(), i, ratio,
                s.eta_off_factor, tolerance);
    EXPECT_NEAR(ratio, s.eta_off_factor, tolerance) << s.scene << " region " << i;
    // And far outside the agreement band: the check can fail.
    EXPECT_GT(std::fabs(ratio - 1.0), 5 * (kSigmas * rel_error + kBiasAllowance));
  }
  EXPECT_GE(lit, 6) << "too few lit regions to judge";
}

class Agreement : public ::testing::TestWithParam<Scenario> {};

TEST_P(Agreement, PathTracingMatchesPhotonMapping) {
  const Scenario& s = GetParam();
  const Comparison c = render_both(s);
  EXPECT_EQ(c.pt.record.nonfinite_samples(), 0u);
  expect_agreement(s, c.pt, c.pm);
  if (s.eta_off_factor > 0) {
    auto scene = build(example_scene(s.scene, s.width, s.height));
    auto params = kPtParams;
    params.push_back({"eta_scaling", "false"});
    const BatchedRegions pt_off = render_batched(scene, "pt", params, s.pt_batches, s.pt_spp_per_batch, kGridX, kGridY);
    expect_eta_disagreement(s, pt_off, c.pm);
  }
}

constexpr double kEta2 = 1.33 * 1.33;

INSTANTIATE_TEST_SUITE_P(
    Scenes, Agreement,
    ::testing::Values(Scenario{"underwater", 64, 48, 24, 24, 24, 2, 40000, 1.0 / kEta2},
                      Scenario{"underwater_reverse", 64, 48, 24, 16, 24, 2, 40000, kEta2},
                      Scenario{"cornell", 48, 48, 24, 16, 24, 2, 40000, 0},
                      Scenario{"glass", 64, 48, 24, 24, 24, 2, 40000, 0},
                      // Shading normals on a diffuse surface: the adjoint correction
                      // on photon bounces and |wi.ns|/|wi.ng| at the lookup.
                      Scenario{"glass", 64, 48, 24, 16, 24, 2, 40000, 0, true},
                      Scenario{"all_lights", 48, 36, 24, 8, 24, 2, 40000, 0, false, kAllLights}),
    [](const auto& info) { return info.param.scene + (info.param.diffuse_blob ? "_diffuse_blob" : ""); });
// (all_lights is not an example scene: its JSON is kAllLights above.)

}  // namespace
}  // namespace snell::test
