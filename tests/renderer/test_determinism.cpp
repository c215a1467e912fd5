// A pixel's random numbers depend only on (seed, pixel, sample index): the same
// scene and seed give the same sums bit for bit whatever the tile size, the
// thread count or the order of the tiles.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>

#include "support.h"

namespace snell::test {
namespace {

void expect_identical(const TileBuffer& a, const TileBuffer& b, const std::string& what) {
  ASSERT_EQ(a.sum().size(), b.sum().size());
  EXPECT_TRUE(a.sum() == b.sum()) << what << ": sums differ";
  EXPECT_TRUE(a.sum_sq() == b.sum_sq()) << what << ": sums of squares differ";
  EXPECT_TRUE(a.samples() == b.samples()) << what << ": sample counts differ";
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

}  // namespace
}  // namespace snell::test
