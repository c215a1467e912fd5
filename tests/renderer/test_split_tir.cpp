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

// What the test measures: the variance reduction from split 1 to split 8 on
// each view, and the verdict. Correct splitting gives the same gain on both
// views (each gets 8 rays). The bug gives TIR one ray, so its gain stays near
// 1. Factor 2 separates the two: the gains' own sampling error over 64 spp and
// hundreds of pixels is ~10%.
struct SplitGains {
  double direct = 0, tir = 0;
  bool tir_gets_the_budget() const { return tir > 0.5 * direct; }
};
SplitGains split_gains(const ImageStats& one, const ImageStats& eight, const std::vector<View>& views) {
  return {relative_variance(one, views, View::FloorDirect) / relative_variance(eight, views, View::FloorDirect),
          relative_variance(one, views, View::FloorByTir) / relative_variance(eight, views, View::FloorByTir)};
}

// `image` with the pixels of one view taken from `other`.
ImageStats with_view_from(ImageStats image, const ImageStats& other, const std::vector<View>& views, View which) {
  for (size_t i = 0; i < views.size(); ++i) {
    if (views[i] != which) continue;
    for (int c = 0; c < 3; ++c) {
      image.rgb[3 * i + c] = other.rgb[3 * i + c];
      image.variance[3 * i + c] = other.variance[3 * i + c];
    }
    image.samples[i] = other.samples[i];
  }
  return image;
}

TEST(SplitAfterTir, MirroredFloorConvergesLikeTheDirectFloor) {
  auto scene = build(example_scene("underwater", 64, 48));
  const std::vector<View> views = classify(*scene);
  const uint64_t spp = 64;
  const ImageStats one = render(scene, "pt", spp, {{"split", "1"}}).stats;
  const ImageStats eight = render(scene, "pt", spp, {{"split", "8"}}).stats;
  const SplitGains gains = split_gains(one, eight, views);
  std::printf("variance reduction from split 1 -> 8: %.2fx on the floor seen directly, %.2fx seen by TIR\n",
              gains.direct, gains.tir);
  std::printf("with split 8, the mirrored floor's relative variance is %.2fx the direct floor's\n",
              relative_variance(eight, views, View::FloorByTir) / relative_variance(eight, views, View::FloorDirect));
  // Splitting must pay off at all for the comparison to mean anything.
  EXPECT_GT(gains.direct, 3.0);
  EXPECT_TRUE(gains.tir_gets_the_budget()) << "the mirrored floor gains " << gains.tir << "x, the direct floor "
                                           << gains.direct << "x";

  // The same verdict on the image the one-ray-after-TIR bug renders: under it,
  // a camera sample whose ray is totally reflected reaches the floor with a
  // budget of one ray, exactly as at split 1, while the floor seen directly
  // keeps its 8. So the bug's split-8 image is the split-8 image with the
  // mirrored floor's pixels from an independent split-1 render (another seed;
  // the sub-sample indices differ from the bug's, their distribution does
  // not). The verdict must reject it. A run with the bug put into
  // divide_split_budget (one ray when n == 1) fails the check above the same
  // way: it measured a gain of 0.95x seen by TIR, this emulation 0.98x.
  const ImageStats one_more = render(scene, "pt", spp, {{"split", "1"}}, 2).stats;
  const ImageStats buggy_eight = with_view_from(eight, one_more, views, View::FloorByTir);
  const SplitGains buggy = split_gains(one, buggy_eight, views);
  std::printf("under the one-ray-after-TIR bug: %.2fx on the floor seen directly, %.2fx seen by TIR\n", buggy.direct,
              buggy.tir);
  EXPECT_FALSE(buggy.tir_gets_the_budget()) << "the check cannot tell the bug from correct splitting";
}

}  // namespace
}  // namespace snell::test
