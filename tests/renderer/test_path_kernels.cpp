// The path tracer's vector kernels (integrators/path_kernels.h) give the same
// bits on every dispatch target: a cluster's workers differ in ISA, and an
// image must not depend on which worker rendered a tile. Each target this CPU
// can run is forced in turn (hwy::SetSupportedTargetsForTest) and the images
// compared bit for bit; the vector sampler is compared with the scalar one
// on every target, across the Sobol and the hashed dimensions and for sample
// indices beyond 2^32.
#include <gtest/gtest.h>

#include <hwy/targets.h>

#include <cstdio>
#include <cstring>
#include <random>
#include <string>

#include "core/lanes.h"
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

TEST(PathKernels, Dim2WithoutTheTableIsTheTable) {
  std::mt19937 rng(5);
  for (int i = 0; i < 1 << 20; ++i) {
    const uint32_t v = i < 1 << 16 ? uint32_t(i) : uint32_t(rng());
    ASSERT_EQ(sobol::dim2_reversed(v), sobol::reverse_bits(sobol::dim2(v))) << v;
  }
}

// Whole images, each target against the first: glass (triangles with vertex
// normals, a dielectric), underwater (quads, a water surface, total internal
// reflection) and the Cornell box (the dense kernels).
TEST(PathKernels, ImagesAreBitIdenticalOnEveryTarget) {
  for (const std::string name : {"glass", "underwater", "cornell"}) {
    auto scene = build(example_scene(name, 40, 30));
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
