// The photon mapper's bias, against the path tracer (unbiased), at the budget
// users get from the `final` quality preset: on every example scene and on an
// open pool of bright tiles, the image means agree within 0.3% and no region
// of a 4x4 grid is more than 2% apart (issue #13's targets). And pm truncates
// paths where pt does, at max_depth segments from the light to the camera.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <ostream>
#include <regex>

#include "support.h"

namespace snell::test {
namespace {

// The final preset's pm budget, read from the one place it is set, so that a
// change there is tested here.
uint32_t final_preset_passes() {
  const std::string text = read_file(source_path("service/coordinator/snell_service/presets.py"));
  const size_t final = text.find("\"final\":");
  std::smatch m;
  const std::regex pm(R"re("pm": \{"budget": \{"passes": (\d+)\}, "params": \{\}\})re");
  const std::string rest = final == std::string::npos ? "" : text.substr(final);
  EXPECT_TRUE(std::regex_search(rest, m, pm)) << "presets.py: no final pm budget with default params";
  return m.empty() ? 64 : uint32_t(std::stoul(m[1]));
}

// An open pool of bright tiles under a sun and a sky, seen from above through
// the water: light trapped under the surface makes long paths, and the walls'
// rims, the water line and the floor's corners are all in view.
const char* kOpenPool = R"({
  "camera": {"position": [0, 4.0, 3.6], "look_at": [0, 0.3, -0.4], "fov_deg": 60, "width": 128, "height": 96},
  "shapes": [
    {"name": "pool floor", "quad": {"corner": [-2, 0, -2], "edge_u": [0, 0, 4], "edge_v": [4, 0, 0]},
     "material": {"diffuse": {"reflectance": [0.85, 0.9, 0.9]}}},
    {"name": "far wall", "quad": {"corner": [-2, 0, -2], "edge_u": [4, 0, 0], "edge_v": [0, 1.3, 0]},
     "material": {"diffuse": {"reflectance": [0.75, 0.85, 0.9]}}},
    {"name": "near wall", "quad": {"corner": [-2, 0, 2], "edge_u": [0, 1.3, 0], "edge_v": [4, 0, 0]},
     "material": {"diffuse": {"reflectance": [0.75, 0.85, 0.9]}}},
    {"name": "left wall", "quad": {"corner": [-2, 0, -2], "edge_u": [0, 1.3, 0], "edge_v": [0, 0, 4]},
     "material": {"diffuse": {"reflectance": [0.75, 0.85, 0.9]}}},
    {"name": "right wall", "quad": {"corner": [2, 0, -2], "edge_u": [0, 0, 4], "edge_v": [0, 1.3, 0]},
     "material": {"diffuse": {"reflectance": [0.75, 0.85, 0.9]}}},
    {"name": "water", "quad": {"corner": [-2, 1.0, -2], "edge_u": [0, 0, 4], "edge_v": [4, 0, 0]},
     "material": {"dielectric": {"ior": 1.33}}},
    {"name": "sun", "quad": {"corner": [-1.5, 6, -1.0], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]},
     "emission": {"radiance": [40, 40, 36]}}],
  "lights": [{"environment": {"radiance": [0.3, 0.4, 0.5]}}]})";

struct Scenario {
  std::string name;
  v1::Scene scene;
};
void PrintTo(const Scenario& s, std::ostream* os) { *os << s.name; }

// Every scene in renderer/scenes at about 128 x 96 pixels, and the open pool.
// The bias is a property of the scene's regions, not of the resolution; pm's
// own noise at the preset is partly its camera samples' (64 a pixel), which
// the pixels of a region average.
std::vector<Scenario> scenarios() {
  std::vector<Scenario> out;
  std::vector<std::string> names;
  for (const auto& entry : std::filesystem::directory_iterator(source_path("renderer/scenes")))
    if (entry.path().extension() == ".json") names.push_back(entry.path().stem().string());
  std::sort(names.begin(), names.end());
  for (const auto& name : names) {
    const v1::Scene full = example_scene(name);
    const double aspect = double(full.camera().width()) / full.camera().height();
    const int w = 4 * int(std::lround(std::sqrt(128.0 * 96.0 * aspect) / 4));
    out.push_back({name, example_scene(name, w, int(std::lround(w / aspect)))});
  }
  out.push_back({"open_pool", scene_from_json(kOpenPool)});
  return out;
}

constexpr int kGrid = 4;
constexpr double kRegionTolerance = 0.02, kMeanTolerance = 0.003;  // issue #13
// The path tracer's own noise is kept well under those: spp doubles until
// every region's standard error is under 0.4% of its mean and the image
// mean's under 0.08% (the standard error is exact for pt: pixels are
// independent). The photon mapper's noise at the preset, from the spread of
// its 16 batches, is bounded too: 1% in the dimmest regions (most are under
// 0.4%), 0.13% for the mean. That estimate is itself uncertain: with 15
// degrees of freedom its 95th percentile is sqrt(chi2(0.95, 15) / 15) = 1.29
// times the true standard error, so the mean's bound is 1.29 x the 0.1% the
// preset gives (cornell measured 0.114% in one run, over the former 0.1% bound).
// So a difference at the tolerance is at least 1.8 combined standard errors
// away in the noisiest region and 2 for the mean, and in most regions 3 or
// more: what the test measures is bias.
constexpr double kPtRegionNoise = 0.004, kPtMeanNoise = 0.0008;
constexpr double kPmRegionNoise = 0.01, kPmMeanNoise = 0.0013;

double relative_error(const RegionMean& m) { return m.mean > 0 ? m.standard_error / m.mean : 0; }

struct Image {
  std::vector<RegionMean> regions;  // row-major over the grid
  RegionMean mean;                  // of the whole image
  uint64_t units = 0;
};


// pt with its defaults, samples doubling until its noise is under the bounds.
Image path_traced(const std::shared_ptr<const Scene>& scene) {
  auto renderer = Renderer::create(scene, integrator_from_params("pt", {}));
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  TileBuffer all(full);
  v1::RenderStats record;
  Image out;
  for (uint64_t next = 64;; next *= 2) {
    TileBuffer more(full);
    renderer->render({full, out.units, uint32_t(next - out.units), 101}, more, record, 0, nullptr);
    all.merge(more);
    out.units = next;
    const ImageStats stats = image_stats(all);
    out.regions = grid_regions(stats, kGrid, kGrid);
    out.mean = image_mean(stats);
    double worst = 0;
    for (const auto& r : out.regions) worst = std::max(worst, relative_error(r));
    if ((worst <= kPtRegionNoise && relative_error(out.mean) <= kPtMeanNoise) || next >= 2048) return out;
  }
}

// pm with its defaults at the preset's passes: two final images (seeds 5 and
// 6) averaged, which keeps their bias and takes sqrt 2 off their noise. Each
// is rendered in 8 batches of every 8th pass, so that the batches are alike
// (the radius shrinks pass by pass) and their spread gives honest standard
// errors: photon mapping correlates the pixels of a pass.
Image photon_mapped(const std::shared_ptr<const Scene>& scene, uint32_t passes, uint64_t* nonfinite) {
  auto renderer = Renderer::create(scene, integrator_from_params("pm", {}));
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  v1::RenderStats record;
  std::vector<std::vector<double>> series(kGrid * kGrid + 1);  // regions, then the whole image
  for (uint64_t seed : {5, 6})
    for (uint32_t b = 0; b < 8; ++b) {
      TileBuffer batch(full);
      for (uint32_t pass = b; pass < passes; pass += 8) renderer->render({full, pass, 1, seed}, batch, record, 0, nullptr);
      const ImageStats stats = image_stats(batch);
      const std::vector<RegionMean> regions = grid_regions(stats, kGrid, kGrid);
      for (size_t i = 0; i < regions.size(); ++i) series[i].push_back(regions[i].mean);
      series.back().push_back(image_mean(stats).mean);
    }
  *nonfinite = record.nonfinite_samples();
  Image out;
  for (const auto& values : series) out.regions.push_back(mean_of_batches(values));
  out.mean = out.regions.back();
  out.regions.pop_back();
  out.units = passes;
  return out;
}

class FinalPreset : public ::testing::TestWithParam<Scenario> {};

TEST_P(FinalPreset, PhotonMappingBiasIsWithinTargets) {
  const Scenario& s = GetParam();
  auto scene = build(s.scene);
  const uint32_t passes = final_preset_passes();
  ASSERT_EQ(passes % 8, 0u);
  const Image pt = path_traced(scene);
  uint64_t nonfinite = 0;
  const Image pm = photon_mapped(scene, passes, &nonfinite);
  double brightest = 0;
  for (const auto& r : pt.regions) brightest = std::max(brightest, r.mean);
  double worst = 0, pm_noise = 0, pt_noise = 0;
  for (size_t i = 0; i < pt.regions.size(); ++i) {
    const RegionMean a = pt.regions[i], b = pm.regions[i];
    if (a.mean < 0.01 * brightest) continue;  // nothing there to be biased
    const double rel = b.mean / a.mean - 1;
    worst = std::max(worst, std::fabs(rel));
    pt_noise = std::max(pt_noise, relative_error(a));
    pm_noise = std::max(pm_noise, relative_error(b));
    std::printf("%s region %2zu: pt %.5f +- %.2f%%  pm %.5f +- %.2f%%  pm/pt - 1 = %+.2f%%\n", s.name.c_str(), i,
                a.mean, 100 * relative_error(a), b.mean, 100 * relative_error(b), 100 * rel);
    EXPECT_LE(std::fabs(rel), kRegionTolerance) << s.name << " region " << i;
  }
  const double mean_rel = pm.mean.mean / pt.mean.mean - 1;
  std::printf("%s: pt %llu spp, pm %u passes; image mean pm/pt - 1 = %+.3f%% (pt +- %.3f%%, pm +- %.3f%%); "
              "worst region %.2f%% (noise: pt <= %.2f%%, pm <= %.2f%%)\n",
              s.name.c_str(), (unsigned long long)pt.units, passes, 100 * mean_rel, 100 * relative_error(pt.mean),
              100 * relative_error(pm.mean), 100 * worst, 100 * pt_noise, 100 * pm_noise);
  EXPECT_LE(std::fabs(mean_rel), kMeanTolerance) << s.name;
  EXPECT_LE(pt_noise, kPtRegionNoise) << "the reference is too noisy to judge a region";
  EXPECT_LE(relative_error(pt.mean), kPtMeanNoise) << "the reference is too noisy to judge the mean";
  EXPECT_LE(pm_noise, kPmRegionNoise) << "pm's own noise takes too much of the region tolerance";
  EXPECT_LE(relative_error(pm.mean), kPmMeanNoise) << "pm's own noise takes too much of the mean tolerance";
  EXPECT_EQ(nonfinite, 0u);
}

INSTANTIATE_TEST_SUITE_P(Scenes, FinalPreset, ::testing::ValuesIn(scenarios()),
                         [](const auto& info) { return info.param.name; });

// pt keeps paths of at most max_depth segments; so must pm, counting the
// photon's segments and the camera's together. At max_depth 3 (direct light
// and one bounce) pm used to add the photons' second bounce too, 8% of the
// Cornell box. Tolerance: 4 combined standard errors (batches) plus 1% for
// the kernel's blur at 16 passes.
TEST(PathLength, PhotonMappingTruncatesAsThePathTracer) {
  auto scene = build(example_scene("cornell", 32, 32));
  for (const char* depth : {"2", "3", "5"}) {
    const BatchedRegions pt = render_batched(scene, "pt", {{"max_depth", depth}}, 8, 32, 1, 1, 3);
    const BatchedRegions pm =
        render_batched(scene, "pm", {{"max_depth", depth}, {"photons_per_pass", "50000"}}, 8, 4, 1, 1, 3);
    const RegionMean a = pt.regions[0], b = pm.regions[0];
    const double se = std::sqrt(a.standard_error * a.standard_error + b.standard_error * b.standard_error);
    std::printf("max_depth %s: pt %.5f +- %.5f, pm %.5f +- %.5f, pm/pt - 1 = %+.2f%%\n", depth, a.mean,
                a.standard_error, b.mean, b.standard_error, 100 * (b.mean / a.mean - 1));
    EXPECT_NEAR(b.mean, a.mean, 4 * se + 0.01 * a.mean) << "max_depth " << depth;
  }
}

// A diffuse panel 0.01 in front of a two-sided emitter, seen from the front:
// nothing lights the side the camera sees, so pt renders it black. pm used to
// light it with the photons on the emitter's face behind it (they face the
// same way, and the gap is under the radius, 0.017 here): kPhotonPlaneSlack
// now keeps them out. Both must be exactly black (with the filter off, pm
// read 2.5 here, half the emitter's radiance).
TEST(SurfaceFilter, PanelInFrontOfATwoSidedEmitterIsBlack) {
  const auto panel_scene = [](double camera_z) {
    return scene_from_json(std::string(R"({
      "camera": {"position": [0, 0, )") + std::to_string(camera_z) + R"(], "look_at": [0, 0, 0], "fov_deg": 18,
                 "width": 16, "height": 16},
      "shapes": [
        {"name": "emitter", "quad": {"corner": [-0.5, -0.5, 0], "edge_u": [1, 0, 0], "edge_v": [0, 1, 0]},
         "emission": {"radiance": [5, 5, 5], "two_sided": true}},
        {"name": "panel", "quad": {"corner": [-0.6, -0.6, 0.01], "edge_u": [1.2, 0, 0], "edge_v": [0, 1.2, 0]},
         "material": {"diffuse": {"reflectance": [0.8, 0.8, 0.8]}}}]})");
  };
  auto front = build(panel_scene(3));
  const RenderResult pt = render(front, "pt", 16);
  const RenderResult pm = render(front, "pm", 4);
  std::printf("panel front: pt mean %.6f, pm mean %.6f\n", image_mean(pt.stats).mean, image_mean(pm.stats).mean);
  EXPECT_EQ(image_mean(pt.stats).mean, 0.0);
  EXPECT_EQ(image_mean(pm.stats).mean, 0.0);
  // From behind, the emitter's back face: the scene is lit at all, in both.
  auto back = build(panel_scene(-3));
  EXPECT_GT(image_mean(render(back, "pt", 4).stats).mean, 1.0);
  EXPECT_GT(image_mean(render(back, "pm", 2).stats).mean, 1.0);
}

}  // namespace
}  // namespace snell::test
