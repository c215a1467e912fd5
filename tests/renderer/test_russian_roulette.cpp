// Russian roulette on the eta-free throughput (README, "Integrators": from
// rr_depth on, the path tracer's roulette uses the throughput with the eta^2
// factors divided out, so crossing water does not end paths).
//
// The eta^2 factors are the only difference between eta_scaling on and off,
// and roulette is the only decision that could see them. So with the same
// seed the two renders must trace exactly the same paths: the same number of
// rays. Roulette on the full throughput would survive with probability
// beta.max() scaled by 1/1.33^2 after the camera path leaves the water and by
// 1.33^2 after it enters, and the ray counts would differ.
#include <gtest/gtest.h>

#include <cmath>

#include "support.h"

namespace snell::test {
namespace {

// Roulette from the first bounce on, deep paths: every bounce past the
// camera's is a roulette decision.
const std::vector<std::pair<std::string, std::string>> kRoulette = {{"rr_depth", "1"}, {"max_depth", "64"}};

std::vector<std::pair<std::string, std::string>> with(std::vector<std::pair<std::string, std::string>> params,
                                                      const std::string& name, const std::string& value) {
  params.push_back({name, value});
  return params;
}

TEST(RussianRoulette, DecisionsIgnoreTheEtaFactor) {
  // Camera under water (paths leave it: beta x 1/1.33^2) and above it (paths
  // enter it: beta x 1.33^2).
  for (const char* name : {"underwater", "underwater_reverse"}) {
    auto scene = build(example_scene(name, 48, 36));
    const RenderResult on = render(scene, "pt", 8, with(kRoulette, "eta_scaling", "true"));
    const RenderResult off = render(scene, "pt", 8, with(kRoulette, "eta_scaling", "false"));
    const double ratio = image_mean(on.stats).mean / image_mean(off.stats).mean;
    std::printf("%s: %llu rays with eta^2, %llu without; image mean ratio %.4f\n", name,
                (unsigned long long)on.record.rays(), (unsigned long long)off.record.rays(), ratio);
    EXPECT_EQ(on.record.camera_paths(), off.record.camera_paths()) << name;
    EXPECT_EQ(on.record.rays(), off.record.rays()) << name << ": roulette saw the eta^2 factor";
    // The factor itself does reach the image (else the check above says nothing):
    // most light crosses the water once, so the ratio is near 1.33^2 or its inverse.
    EXPECT_GT(std::fabs(std::log(ratio)), 0.25) << name;
  }
}

// Roulette from the first bounce changes no region of the pool beyond noise,
// compared with no roulette at all (rr_depth = max_depth). 4.5 combined
// standard errors from 16 batches, 12 regions: a correct renderer fails with
// probability < 1e-4.
TEST(RussianRoulette, IsUnbiased) {
  auto scene = build(example_scene("underwater", 48, 36));
  const BatchedRegions rr = render_batched(scene, "pt", kRoulette, 16, 8, 4, 3);
  const BatchedRegions none = render_batched(scene, "pt", {{"rr_depth", "64"}, {"max_depth", "64"}}, 16, 8, 4, 3);
  double worst = 0;
  for (size_t i = 0; i < rr.regions.size(); ++i) {
    const double se = std::hypot(rr.regions[i].standard_error, none.regions[i].standard_error);
    const double diff = std::fabs(rr.regions[i].mean - none.regions[i].mean);
    worst = std::max(worst, diff / se);
    EXPECT_LE(diff, 4.5 * se) << "region " << i;
  }
  std::printf("roulette from depth 1 against none: worst region %.2f standard errors; %llu rays against %llu\n", worst,
              (unsigned long long)rr.record.rays(), (unsigned long long)none.record.rays());
  // Roulette must actually end paths for this to test it.
  EXPECT_LT(rr.record.rays(), none.record.rays() * 9 / 10);
}

}  // namespace
}  // namespace snell::test
