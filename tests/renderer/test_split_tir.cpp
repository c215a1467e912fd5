// Splitting after total internal reflection. Under water, the camera sees the
// pool floor directly and, above the critical angle, mirrored in the underside
// of the surface. Both views must get the whole first-bounce budget of `split`
// rays. A known bug gives the reflected branch one ray after TIR: the mirrored
// floor then converges `split` times slower than the direct one.
#include <gtest/gtest.h>

#include <cmath>

#include "scene/scene.h"
#include "support.h"

namespace snell::test {
namespace {

enum class View { Other, FloorDirect, FloorByTir };

// Classify each pixel by its central camera ray.
std::vector<View> classify(const Scene& scene) {
  const Camera& camera = scene.camera();
  std::vector<View> views(size_t(camera.width()) * camera.height(), View::Other);
  auto is_floor = [](const SurfaceHit& h) { return std::fabs(h.ng.y) > 0.99f && h.p.y < 0.01f; };
  for (int y = 0; y < camera.height(); ++y)
    for (int x = 0; x < camera.width(); ++x) {
      const Ray ray = camera.generate(x + 0.5f, y + 0.5f);
      SurfaceHit hit;
      if (!scene.intersect(ray, &hit)) continue;
      View& v = views[size_t(y) * camera.width() + x];
      if (is_floor(hit)) {
        v = View::FloorDirect;
        continue;
      }
      // The water surface from below, past the critical angle (cos < sqrt(1 - 1/1.33^2)).
      if (!scene.material_of(hit).is_specular() || ray.d.y <= 0) continue;
      if (ray.d.y >= std::sqrt(1 - 1 / (1.33f * 1.33f))) continue;
      SurfaceHit mirrored;
      const Vec3 reflected{ray.d.x, -ray.d.y, ray.d.z};
      if (scene.intersect(spawn_ray(hit, reflected), &mirrored) && is_floor(mirrored)) v = View::FloorByTir;
    }
  return views;
}

// Mean per-sample relative variance (variance of one sample over mean^2) of a view.
double relative_variance(const ImageStats& image, const std::vector<View>& views, View which) {
  double sum = 0;
  int n = 0;
  for (size_t i = 0; i < views.size(); ++i) {
    if (views[i] != which) continue;
    const double mean = (image.rgb[3 * i] + image.rgb[3 * i + 1] + image.rgb[3 * i + 2]) / 3;
    const double var = (image.variance[3 * i] + image.variance[3 * i + 1] + image.variance[3 * i + 2]) / 3;
    if (mean <= 0) continue;
    sum += var * image.samples[i] / (mean * mean);
    ++n;
  }
  EXPECT_GT(n, 50) << "too few pixels in the view";
  return sum / n;
}

TEST(SplitAfterTir, MirroredFloorConvergesLikeTheDirectFloor) {
  auto scene = build(example_scene("underwater", 64, 48));
  const std::vector<View> views = classify(*scene);
  const uint64_t spp = 64;
  const ImageStats one = render(scene, "pt", spp, {{"split", "1"}}).stats;
  const ImageStats eight = render(scene, "pt", spp, {{"split", "8"}}).stats;
  const double direct_gain =
      relative_variance(one, views, View::FloorDirect) / relative_variance(eight, views, View::FloorDirect);
  const double tir_gain =
      relative_variance(one, views, View::FloorByTir) / relative_variance(eight, views, View::FloorByTir);
  const double tir_vs_direct =
      relative_variance(eight, views, View::FloorByTir) / relative_variance(eight, views, View::FloorDirect);
  std::printf("variance reduction from split 1 -> 8: %.2fx on the floor seen directly, %.2fx seen by TIR\n",
              direct_gain, tir_gain);
  std::printf("with split 8, the mirrored floor's relative variance is %.2fx the direct floor's\n", tir_vs_direct);
  // Splitting must pay off at all for the comparison to mean anything.
  EXPECT_GT(direct_gain, 3.0);
  // Correct splitting: the same gain on both views (each gets 8 rays). The bug
  // gives TIR one ray, so its gain stays near 1. Factor 2 separates the two:
  // the gains' own sampling error over 64 spp and hundreds of pixels is ~10%.
  EXPECT_GT(tir_gain, 0.5 * direct_gain);
}

}  // namespace
}  // namespace snell::test
