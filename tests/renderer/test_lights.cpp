// Light selection tables: never a zero-weight light, remapped numbers in [0, 1).
#include <gtest/gtest.h>

#include <cmath>

#include "scene/lights.h"
#include "support.h"

namespace snell::test {
namespace {

TEST(Distribution1D, NeverPicksZeroWeightsAndRemapsInsideTheUnitInterval) {
  const Distribution1D d({0.0, 3.0, 0.0, 1e-30, 1.0, 0.0});
  const float largest_below_one = std::nextafter(1.0f, 0.0f);
  int bad = 0;
  for (int k = 0; k <= 1 << 20; ++k) {
    const float u = k == (1 << 20) ? largest_below_one : float(k) / float(1 << 20);
    float p = 0, remapped = -1;
    const int i = d.sample(u, &p, &remapped);
    bad += d.probability(i) == 0 || p != d.probability(i) || !(remapped >= 0 && remapped < 1);
  }
  EXPECT_EQ(bad, 0);
  // At every entry boundary (where rounding bites) the neighbours are fine too.
  for (float u : {0.75f, std::nextafter(0.75f, 0.0f), std::nextafter(0.75f, 1.0f), 0.0f, largest_below_one}) {
    float p, remapped;
    const int i = d.sample(u, &p, &remapped);
    EXPECT_GT(d.probability(i), 0) << u;
    EXPECT_GE(remapped, 0.0f) << u;
    EXPECT_LT(remapped, 1.0f) << u;
  }
}

// A scene of nothing but degenerate triangles still frames and renders (black).
TEST(Scene, OnlyDegenerateGeometryRendersFinite) {
  auto scene = build(scene_from_json(R"({"shapes": [{"mesh": {"positions": [1, 1, 1, 1, 1, 1, 1, 1, 1],
                                                            "indices": [0, 1, 2]}}]})"));
  EXPECT_EQ(build_report(*scene).triangles(), 0u);
  const RenderResult r = render(scene, "pt", 2);
  EXPECT_EQ(r.record.nonfinite_samples(), 0u);
  // No geometry: the camera sees the default white sky.
  EXPECT_FLOAT_EQ(r.stats.rgb[0], 1.0f);
}

}  // namespace
}  // namespace snell::test
