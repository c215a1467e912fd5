// The batched path tracer (integrators/path_batch.h) against the one-path-at-a-
// time reference loop (integrators/path_reference.h), and its own guarantees:
// an image independent of the batch size (so of where a batch boundary falls
// among a pixel's samples), the tile size and the thread count; memory fixed
// per thread; cancellation.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "integrators/path.h"
#include "integrators/path_reference.h"
#include "support.h"

namespace snell::test {
namespace {

const std::vector<std::string> kExamples = {"cornell", "underwater", "underwater_reverse", "glass", "metals", "lights"};

// Besides the example scenes: metals under one quad light (the glossy and
// specular kernels), and every light type at once (the scalar shading path,
// the environment, a point light, light selection).
const char* kMetals = R"({
  "camera": {"position": [0, 1.4, 4], "look_at": [0, 0.5, 0], "fov_deg": 45, "width": 48, "height": 36},
  "shapes": [
    {"quad": {"corner": [-3, 0, 3], "edge_u": [6, 0, 0], "edge_v": [0, 0, -6]},
     "material": {"diffuse": {"reflectance": [0.6, 0.6, 0.6]}}},
    {"sphere": {"center": [-0.6, 0.5, 0], "radius": 0.5}, "material": {"rough_conductor": {"roughness": 0.3}}},
    {"sphere": {"center": [0.7, 0.4, 0.4], "radius": 0.4}, "material": {"conductor": {}}},
    {"quad": {"corner": [-0.5, 2.2, -0.5], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}, "emission": {"radiance": [8, 8, 8]}}]})";
const char* kLights = R"({
  "camera": {"position": [0, 1.6, 4.5], "look_at": [0, 0.5, 0], "fov_deg": 45, "width": 48, "height": 36},
  "shapes": [
    {"quad": {"corner": [-3, 0, 3], "edge_u": [6, 0, 0], "edge_v": [0, 0, -6]},
     "material": {"diffuse": {"reflectance": [0.6, 0.6, 0.6]}}},
    {"sphere": {"center": [-0.6, 0.5, 0], "radius": 0.5}, "material": {"diffuse": {"reflectance": [0.8, 0.3, 0.2]}}},
    {"sphere": {"center": [0.7, 0.4, 0.4], "radius": 0.4}, "material": {"rough_conductor": {"roughness": 0.3}}},
    {"quad": {"corner": [1, 2.2, -0.5], "edge_u": [0, 0, 1], "edge_v": [1, 0, 0]}, "emission": {"radiance": [4, 4, 4]}}],
  "lights": [{"point": {"position": [-1, 2.5, 1.5], "intensity": [3, 3, 3]}},
             {"environment": {"radiance": [0.25, 0.3, 0.4]}}]})";

std::shared_ptr<const Scene> test_scene(const std::string& name) {
  if (name == "metals") return build(scene_from_json(kMetals));
  if (name == "lights") return build(scene_from_json(kLights));
  return build(example_scene(name, 48, 36));
}

void expect_identical(const TileBuffer& a, const TileBuffer& b, const std::string& what) {
  ASSERT_EQ(a.sum().size(), b.sum().size());
  EXPECT_TRUE(a.sum() == b.sum()) << what << ": sums differ";
  EXPECT_TRUE(a.sum_sq() == b.sum_sq()) << what << ": sums of squares differ";
  EXPECT_TRUE(a.samples() == b.samples()) << what << ": sample counts differ";
}

// The pt config with every default filled in, as Renderer::create makes it.
v1::Integrator pt_config(const std::vector<std::pair<std::string, std::string>>& params = {}) {
  static const auto scene = build(example_scene("cornell", 4, 4));
  return Renderer::create(scene, integrator_from_params("pt", params))->config();
}

// The batched loop over the whole image as one tile on `threads` threads.
TileBuffer render_batched_loop(const std::shared_ptr<const Scene>& scene, const v1::Integrator& config, uint64_t first,
                               uint32_t spp, uint64_t seed, uint32_t lanes, int threads = 1,
                               v1::RenderStats* stats = nullptr) {
  BatchOptions options;
  options.lanes = lanes;
  PathTracer tracer(scene, config, options);
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  TileBuffer out(full);
  v1::RenderStats local;
  tracer.render({full, first, spp, seed}, out, stats ? *stats : local, threads, nullptr);
  return out;
}

TileBuffer render_reference_loop(const std::shared_ptr<const Scene>& scene, const v1::Integrator& config,
                                 uint64_t first, uint32_t spp, uint64_t seed) {
  const ReferencePathTracer reference(*scene, path_settings(config));
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  TileBuffer out(full);
  Counters counters;
  reference.render({full, first, spp, seed}, out, 0, counters);
  return out;
}

// Region means of independent batches of samples, and their standard errors
// from the spread of the batch means (as support.h's render_batched).
struct Regions {
  std::vector<double> mean, standard_error;
};
template <typename Render>
Regions batch_regions(const std::shared_ptr<const Scene>& scene, int batches, uint32_t spp, int gx, int gy,
                      Render&& render) {
  const int w = image_width(*scene), h = image_height(*scene);
  std::vector<std::vector<double>> means(size_t(gx) * gy);
  for (int b = 0; b < batches; ++b) {
    const ImageStats s = image_stats(render(uint64_t(b) * spp, spp));
    for (int y = 0; y < gy; ++y)
      for (int x = 0; x < gx; ++x) {
        const Rect r{x * w / gx, y * h / gy, (x + 1) * w / gx - x * w / gx, (y + 1) * h / gy - y * h / gy};
        means[size_t(y) * gx + x].push_back(region_mean(s, r).mean);
      }
  }
  Regions out;
  for (const auto& m : means) {
    double mean = 0, var = 0;
    for (double v : m) mean += v / double(m.size());
    for (double v : m) var += (v - mean) * (v - mean) / double(m.size() - 1);
    out.mean.push_back(mean);
    out.standard_error.push_back(std::sqrt(var / double(m.size())));
  }
  return out;
}

class AgainstReference : public ::testing::TestWithParam<std::string> {};

// Independent samples (different seeds) of the two loops agree region by
// region. Tolerance: |difference| <= 5 combined standard errors, each from 12
// batch means (Student t with 11 degrees of freedom: P(|t| > 5) = 4e-4 per
// region, 12 regions per scene), plus 0.2% of the mean for float summation
// order, which differs between the loops in no way that should show.
TEST_P(AgainstReference, RegionsAgreeWithinNoise) {
  auto scene = test_scene(GetParam());
  const v1::Integrator config = pt_config();
  constexpr int kBatches = 12, kGx = 4, kGy = 3;
  constexpr uint32_t kSpp = 4;
  const Regions batched = batch_regions(scene, kBatches, kSpp, kGx, kGy, [&](uint64_t first, uint32_t spp) {
    return render_batched_loop(scene, config, first, spp, 11, 256);
  });
  const Regions reference = batch_regions(scene, kBatches, kSpp, kGx, kGy, [&](uint64_t first, uint32_t spp) {
    return render_reference_loop(scene, config, first, spp, 22);
  });
  double worst = 0, brightest = 0;
  for (double m : reference.mean) brightest = std::max(brightest, m);
  EXPECT_GT(brightest, 0.01) << GetParam() << ": a dark image would test nothing";
  for (size_t r = 0; r < batched.mean.size(); ++r) {
    const double diff = std::fabs(batched.mean[r] - reference.mean[r]);
    const double se = std::hypot(batched.standard_error[r], reference.standard_error[r]);
    const double allowed = 5 * se + 0.002 * reference.mean[r];
    worst = std::max(worst, diff / std::max(allowed, 1e-30));
    EXPECT_LE(diff, allowed) << GetParam() << " region " << r << ": batched " << batched.mean[r] << " reference "
                             << reference.mean[r] << " (se " << se << ")";
  }
  std::printf("%s: worst region difference %.2f of the allowed\n", GetParam().c_str(), worst);
}

// With the same seed the two loops draw the same numbers for the same paths,
// so pixels agree bit for bit wherever Embree reports the same primitives for
// a ray traced alone as in a packet (every ray, on the machines this was run
// on; an edge hit can differ on some ISAs: 1 ray in 10^6 on AVX2 Embree).
TEST_P(AgainstReference, SameSeedGivesTheSamePixels) {
  auto scene = test_scene(GetParam());
  const v1::Integrator config = pt_config();
  const TileBuffer a = render_batched_loop(scene, config, 0, 4, 5, 256);
  const TileBuffer b = render_reference_loop(scene, config, 0, 4, 5);
  size_t same = 0;
  const size_t pixels = a.samples().size();
  for (size_t i = 0; i < pixels; ++i)
    same += a.sum()[3 * i] == b.sum()[3 * i] && a.sum()[3 * i + 1] == b.sum()[3 * i + 1] &&
            a.sum()[3 * i + 2] == b.sum()[3 * i + 2];
  std::printf("%s: %zu of %zu pixels bit-identical to the reference loop\n", GetParam().c_str(), same, pixels);
  EXPECT_GE(double(same), 0.99 * double(pixels));
  EXPECT_TRUE(a.samples() == b.samples());
}

INSTANTIATE_TEST_SUITE_P(Scenes, AgainstReference, ::testing::ValuesIn(kExamples),
                         [](const auto& info) { return info.param; });

// A batch of 16 lanes holds 4 camera samples at split 4, so with 5 samples
// per pixel every batch boundary falls inside some pixel's samples; batches
// of 48 and 1024 lanes cut elsewhere. Threads split the rows differently.
TEST(BatchedDeterminism, BatchSizeAndThreadsDoNotChangeTheImage) {
  for (const std::string name : {"glass", "underwater"}) {
    auto scene = build(example_scene(name, 40, 30));
    const v1::Integrator config = pt_config();
    const TileBuffer reference = render_batched_loop(scene, config, 0, 5, 3, 1024);
    expect_identical(reference, render_batched_loop(scene, config, 0, 5, 3, 16), name + ": 16 lanes");
    expect_identical(reference, render_batched_loop(scene, config, 0, 5, 3, 48), name + ": 48 lanes");
    expect_identical(reference, render_batched_loop(scene, config, 0, 5, 3, 1024, 2), name + ": 2 threads");
    // Tiles of 7 pixels through render_image, and a split larger than the batch asked for.
    expect_identical(reference, render(scene, "pt", 5, {}, 3, 2, 7).image, name + ": 7-pixel tiles");
    const v1::Integrator split9 = pt_config({{"split", "9"}});
    expect_identical(render_batched_loop(scene, split9, 0, 3, 3, 16), render_batched_loop(scene, split9, 0, 3, 3, 1024),
                     name + ": split 9 in 16 lanes");
  }
}

// At split 1 the hit kernel itself turns camera segments into their first
// bounce's continuation; the reference loop and other batch sizes agree.
TEST(BatchedDeterminism, SplitOneMatchesTheReferenceBitForBit) {
  for (const std::string name : {"cornell", "underwater"}) {
    auto scene = build(example_scene(name, 40, 30));
    const v1::Integrator config = pt_config({{"split", "1"}});
    const TileBuffer batched = render_batched_loop(scene, config, 0, 6, 4, 1024);
    expect_identical(batched, render_batched_loop(scene, config, 0, 6, 4, 16), name + ": split 1, 16 lanes");
    expect_identical(batched, render_reference_loop(scene, config, 0, 6, 4), name + ": split 1, the reference");
  }
}

// Sample ranges render the same as the whole: a worker may get spp 0..3 and
// another 4..7 of the same tile.
TEST(BatchedDeterminism, SampleRangesAddUpToTheWhole) {
  auto scene = build(example_scene("underwater_reverse", 24, 18));
  const v1::Integrator config = pt_config();
  const TileBuffer whole = render_batched_loop(scene, config, 0, 6, 9, 64);
  TileBuffer parts = render_batched_loop(scene, config, 0, 2, 9, 64);
  parts.merge(render_batched_loop(scene, config, 2, 4, 9, 64));
  // Merging adds per-pixel double sums in another order: equal to rounding.
  for (size_t i = 0; i < whole.sum().size(); ++i)
    ASSERT_NEAR(whole.sum()[i], parts.sum()[i], 1e-9 * std::max(1.0, std::fabs(whole.sum()[i])));
  EXPECT_TRUE(whole.samples() == parts.samples());
}

// The batch's memory is fixed when it is made: the same for a 16x12 image as
// for a 160x120 one, and reported in the stats record.
TEST(BatchedMemory, FixedPerThreadAndReported) {
  v1::RenderStats small, large;
  const v1::Integrator config = pt_config();
  const uint32_t lanes = BatchOptions{}.lanes;
  render_batched_loop(build(example_scene("cornell", 16, 12)), config, 0, 1, 1, lanes, 1, &small);
  render_batched_loop(build(example_scene("cornell", 160, 120)), config, 0, 1, 1, lanes, 1, &large);
  std::printf("path state: %llu bytes per thread\n", (unsigned long long)small.path_state_bytes());
  EXPECT_GT(small.path_state_bytes(), lanes * 100u);  // at least ~100 bytes per lane
  EXPECT_LT(small.path_state_bytes(), 8u << 20);
  EXPECT_EQ(small.path_state_bytes(), large.path_state_bytes());
  // Through render_image too (the CLI's and the tests' driver).
  const RenderResult r = render(build(example_scene("cornell", 32, 32)), "pt", 1);
  EXPECT_EQ(r.record.path_state_bytes(), small.path_state_bytes());
}

TEST(BatchedCancel, StopsWhenCancelled) {
  auto scene = build(example_scene("cornell", 64, 64));
  PathTracer tracer(scene, pt_config());
  const Rect full{0, 0, 64, 64};
  TileBuffer out(full);
  v1::RenderStats stats;
  std::atomic<bool> cancel{true};
  tracer.render({full, 0, 64, 1}, out, stats, 1, &cancel);
  EXPECT_EQ(stats.camera_paths(), 0u);
}

}  // namespace
}  // namespace snell::test
