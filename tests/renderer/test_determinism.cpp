// A pixel's random numbers depend only on (seed, pixel, sample index): the same
// scene and seed give the same sums bit for bit whatever the tile size, the
// thread count, the order of the tiles or the sample ranges they are rendered in.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <sstream>

#include "support.h"

namespace snell::test {
namespace {

// The pixels whose sums differ, for the failure message.
std::string differing_pixels(const TileBuffer& a, const TileBuffer& b) {
  std::ostringstream out;
  out.precision(17);
  int n = 0;
  for (size_t i = 0; i < a.samples().size() && a.sum().size() == b.sum().size(); ++i) {
    if (std::equal(a.sum().begin() + 3 * i, a.sum().begin() + 3 * i + 3, b.sum().begin() + 3 * i)) continue;
    if (++n <= 5)
      out << " (" << i % a.rect().width << ", " << i / a.rect().width << "): red " << a.sum()[3 * i] << " vs "
          << b.sum()[3 * i] << ";";
  }
  return std::to_string(n) + " pixels differ:" + out.str();
}

void expect_identical(const TileBuffer& a, const TileBuffer& b, const std::string& what) {
  ASSERT_EQ(a.sum().size(), b.sum().size());
  EXPECT_TRUE(a.sum() == b.sum()) << what << ": sums differ, " << differing_pixels(a, b);
  EXPECT_TRUE(a.sum_sq() == b.sum_sq()) << what << ": sums of squares differ";
  EXPECT_TRUE(a.samples() == b.samples()) << what << ": sample counts differ";
  EXPECT_TRUE(a.replica_sum() == b.replica_sum()) << what << ": replica sums differ";
}

// Tiles rendered one by one, in a shuffled order, each on one thread.
TileBuffer render_shuffled(const std::shared_ptr<const Scene>& scene, const std::string& integrator,
                           const std::vector<std::pair<std::string, std::string>>& params, uint64_t samples,
                           int tile_size) {
  auto renderer = Renderer::create(scene, integrator_from_params(integrator, params));
  const int w = image_width(*scene), h = image_height(*scene);
  std::vector<Rect> tiles = image_tiles(w, h, tile_size);
  std::shuffle(tiles.begin(), tiles.end(), std::mt19937(12345));
  TileBuffer image({0, 0, w, h});
  v1::RenderStats stats;
  const bool pass_major = renderer->passes_span_image();
  for (uint64_t round = 0; round < (pass_major ? samples : 1); ++round)
    for (const Rect& r : tiles) {
      TileBuffer tile(r);
      renderer->render({r, pass_major ? round : 0, uint32_t(pass_major ? 1 : samples), 1}, tile, stats, 1, nullptr);
      image.merge(tile);
    }
  return image;
}

struct Case {
  std::string name, integrator;
  uint64_t samples;
  std::vector<std::pair<std::string, std::string>> params;
};

class Determinism : public ::testing::TestWithParam<Case> {};

TEST_P(Determinism, TileSizeThreadsAndOrderDoNotChangeTheImage) {
  const Case& c = GetParam();
  auto scene = build(example_scene(c.name, 40, 30));
  const RenderResult reference = render(scene, c.integrator, c.samples, c.params, 1, 2, 32);
  expect_identical(reference.image, render(scene, c.integrator, c.samples, c.params, 1, 1, 32).image, "1 thread");
  expect_identical(reference.image, render(scene, c.integrator, c.samples, c.params, 1, 2, 7).image, "tile 7");
  expect_identical(reference.image, render(scene, c.integrator, c.samples, c.params, 1, 2, 64).image, "tile 64");
  expect_identical(reference.image, render_shuffled(scene, c.integrator, c.params, c.samples, 16), "shuffled tiles");
  // And the seed matters.
  const RenderResult other = render(scene, c.integrator, c.samples, c.params, 2, 2, 32);
  EXPECT_FALSE(reference.image.sum() == other.image.sum());
}

INSTANTIATE_TEST_SUITE_P(Integrators, Determinism,
                         ::testing::Values(Case{"glass", "pt", 4, {}},
                                           Case{"underwater", "pt", 4, {}},
                                           Case{"glass", "pm", 3, {{"photons_per_pass", "5000"}}}),
                         [](const auto& info) { return info.param.name + "_" + info.param.integrator; });

// The service renders a tile's samples in passes, [first, first + count) each,
// and adds them up; the CLI renders [0, n) at once. Rendered into one buffer,
// pass after pass, a pixel's samples are added in the same order as in one
// render, so the sums must be equal bit for bit (tolerance 0): any difference
// is a sample whose value depends on where its range begins. The case is the
// one that differed (README.md, on what an image depends on): the Cornell box
// at 64x64 in one 64x64 tile at 811 spp, in the passes the coordinator makes
// of it by default (1, 2, 4, ..., 32, then 32 at a time: the last is [799,
// 811)), and cut once at 511. The cause was camera rays through an edge two
// triangles share (the short block's corner, a wall's diagonal), met by both
// at one t: Embree chose one by its traversal, which the batch picks by timing
// (embree/bvh.cpp, ties; test_bvh_ties.cpp). The 4096 pixels at 811 spp trace
// about 10^8 rays, of which a few are such ties: fewer pixels may have none.
TileBuffer render_ranges(Renderer& renderer, Rect rect, const std::vector<std::pair<uint64_t, uint64_t>>& ranges) {
  TileBuffer out(rect);
  v1::RenderStats stats;
  for (const auto& [first, count] : ranges) renderer.render({rect, first, uint32_t(count), 0}, out, stats, 0, nullptr);
  return out;
}

TEST(SampleRanges, SplitRangesRenderTheSameSamples) {
  constexpr uint64_t kSpp = 811, kCap = 32;
  auto scene = build(example_scene("cornell", 64, 64));
  auto renderer = Renderer::create(scene, integrator_from_params("pt", {}));
  const Rect tile{0, 0, 64, 64};
  std::vector<std::pair<uint64_t, uint64_t>> passes;
  for (uint64_t first = 0, count = 1; first < kSpp; first += count, count = std::min(2 * count, kCap))
    passes.push_back({first, std::min(count, kSpp - first)});
  ASSERT_EQ(passes.back(), std::make_pair(uint64_t{799}, uint64_t{12}));

  const TileBuffer whole = render_ranges(*renderer, tile, {{0, kSpp}});
  const TileBuffer in_passes = render_ranges(*renderer, tile, passes);
  expect_identical(whole, in_passes, "the service's passes");
  const TileBuffer cut = render_ranges(*renderer, tile, {{0, 511}, {511, kSpp - 511}});
  expect_identical(whole, cut, "[0, 511) + [511, 811)");
}

}  // namespace
}  // namespace snell::test
