// The path tracer's vector kernels (integrators/path_kernels.h) give the same
// bits on every dispatch target: a cluster's workers differ in ISA, and an
// image must not depend on which worker rendered a tile. Each target this CPU
// can run is forced in turn (hwy::SetSupportedTargetsForTest) and the images
// compared bit for bit; the vector sampler is compared with the scalar one
// on every target, across the Sobol and the hashed dimensions and for sample
// indices beyond 2^32.
#include <gtest/gtest.h>

#include <hwy/targets.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "core/lanes.h"
#include "core/sampling.h"
#include "core/sampler.h"
#include "integrators/path_kernels.h"
#include "support.h"

namespace snell::test {
namespace {

// Restores Highway's own target choice at the end of a test.
struct ForcedTarget {
  explicit ForcedTarget(int64_t target) { hwy::SetSupportedTargetsForTest(target); }
  ~ForcedTarget() { hwy::SetSupportedTargetsForTest(0); }
};

TEST(PathKernels, EveryTargetIsDispatchedAndSeen) {
  const std::vector<int64_t> targets = kernel_targets();
  ASSERT_FALSE(targets.empty());
  std::string names;
  for (int64_t t : targets) {
    ForcedTarget forced(t);
    EXPECT_STREQ(kernel_target(), hwy::TargetName(t)) << "forcing a target must change the dispatch";
    names += std::string(names.empty() ? "" : ", ") + hwy::TargetName(t);
  }
  std::printf("kernel targets on this CPU: %s (default %s)\n", names.c_str(), kernel_target());
  // This machine's CPU runs AVX2 at least; a build that compiled only the
  // scalar fallback would make the comparisons below vacuous.
  EXPECT_GE(targets.size(), 2u);
}

TEST(PathKernels, SamplerMatchesTheScalarSamplerOnEveryTarget) {
  constexpr size_t kStates = 4096;
  LaneArray<uint64_t> key(kStates), index(kStates);
  LaneArray<uint32_t> dim(kStates);
  std::mt19937_64 rng(99);
  for (size_t i = 0; i < kStates; ++i) {
    key[i] = rng();
    // Small indices, indices at the 2^32 boundary and huge ones.
    index[i] = i % 3 == 0 ? rng() % 4096 : (i % 3 == 1 ? (uint64_t(1) << 32) - 2 + rng() % 4 : rng());
    dim[i] = uint32_t(rng() % 40);  // Sobol below 16, hashed above, and the 2D draw at 15
  }
  std::vector<float> u0(kStates), x0(kStates), y0(kStates);
  for (size_t i = 0; i < kStates; ++i) {
    Sampler a = Sampler::resume(key[i], index[i], dim[i]);
    u0[i] = a.next_1d();
    Sampler b = Sampler::resume(key[i], index[i], dim[i]);
    const Vec2f v = b.next_2d();
    x0[i] = v.x;
    y0[i] = v.y;
  }
  for (int64_t t : kernel_targets()) {
    ForcedTarget forced(t);
    LaneArray<float> u(kStates), x(kStates), y(kStates);
    kernel_sampler_draws(key.data(), index.data(), dim.data(), kStates, u.data(), x.data(), y.data());
    size_t wrong = 0;
    for (size_t i = 0; i < kStates; ++i)
      wrong += std::memcmp(&u[i], &u0[i], 4) != 0 || std::memcmp(&x[i], &x0[i], 4) != 0 ||
               std::memcmp(&y[i], &y0[i], 4) != 0;
    EXPECT_EQ(wrong, 0u) << hwy::TargetName(t) << ": vector draws differ from the scalar sampler";
  }
}

// GGX sampling takes cos and sin of 2 pi u from cos_sin_2pi, which the
// kernels repeat bit for bit; it must be as good as libm's. The bound is the
// quarter-range polynomial's truncation (3.2e-9) plus a few float roundings
// of values up to 1: 2e-7.
TEST(PathKernels, CosSin2PiIsWithinTwoTenMillionthsOfLibm) {
  double worst = 0;
  for (int i = 0; i < 1 << 22; ++i) {
    const float u = float(i) * 0x1p-22f;
    const Vec2f cs = cos_sin_2pi(u);
    const double phi = 2 * 3.14159265358979323846 * double(u);
    worst = std::max({worst, std::fabs(cs.x - std::cos(phi)), std::fabs(cs.y - std::sin(phi))});
  }
  std::printf("cos_sin_2pi: worst error %.3g over 2^22 points of [0, 1)\n", worst);
  EXPECT_LT(worst, 2e-7);
}

TEST(PathKernels, Dim2WithoutTheTableIsTheTable) {
  std::mt19937 rng(5);
  for (int i = 0; i < 1 << 20; ++i) {
    const uint32_t v = i < 1 << 16 ? uint32_t(i) : uint32_t(rng());
    ASSERT_EQ(sobol::dim2_reversed(v), sobol::reverse_bits(sobol::dim2(v))) << v;
  }
}

// A rough conductor sphere and a mirror under one quad light: the glossy and
// the specular kernels.
const char* kMetals = R"({
  "camera": {"position": [0, 1.4, 4], "look_at": [0, 0.5, 0], "fov_deg": 45, "width": 40, "height": 30},
  "shapes": [
    {"quad": {"corner": [-3, 0, 3], "edge_u": [6, 0, 0], "edge_v": [0, 0, -6]},
     "material": {"diffuse": {"reflectance": [0.6, 0.6, 0.6]}}},
    {"sphere": {"center": [-0.6, 0.5, 0], "radius": 0.5}, "material": {"rough_conductor": {"roughness": 0.3}}},
    {"sphere": {"center": [0.7, 0.4, 0.4], "radius": 0.4}, "material": {"conductor": {}}},
    {"quad": {"corner": [-0.5, 2.2, -0.5], "edge_u": [1, 0, 0], "edge_v": [0, 0, 1]}, "emission": {"radiance": [8, 8, 8]}}]})";

// Whole images, each target against the first: glass (triangles with vertex
// normals, a dielectric), underwater (quads, a water surface, total internal
// reflection), the Cornell box (the dense kernels) and the metals.
TEST(PathKernels, ImagesAreBitIdenticalOnEveryTarget) {
  for (const std::string name : {"glass", "underwater", "cornell", "metals"}) {
    auto scene = build(name == "metals" ? scene_from_json(kMetals) : example_scene(name, 40, 30));
    std::vector<int64_t> targets = kernel_targets();
    std::vector<TileBuffer> images;
    for (int64_t t : targets) {
      ForcedTarget forced(t);
      images.push_back(render(scene, "pt", 4, {}, 3, 1, 16).image);
    }
    for (size_t k = 1; k < images.size(); ++k) {
      EXPECT_TRUE(images[k].sum() == images[0].sum())
          << name << ": " << hwy::TargetName(targets[k]) << " differs from " << hwy::TargetName(targets[0]);
      EXPECT_TRUE(images[k].sum_sq() == images[0].sum_sq()) << name;
    }
    std::printf("%s: %zu targets, identical images\n", name.c_str(), targets.size());
  }
}

}  // namespace
}  // namespace snell::test
