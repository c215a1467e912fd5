// The error estimate from independent replicas (snell/tile_buffer.h) against
// the error measured on a converged reference, the cost of the replicas in
// error, and the stop rule of open-ended renders.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "core/sampler.h"
#include "support.h"

namespace snell::test {
namespace {

// Measured relMSE of `image` against `reference` on the per-pixel channel
// average, eps 1e-2: the definition the estimate estimates.
double measured_rel_mse(const TileBuffer& image, const TileBuffer& reference) {
  const auto& s = image.sum();
  const auto& r = reference.sum();
  double total = 0;
  const size_t pixels = image.samples().size();
  for (size_t i = 0; i < pixels; ++i) {
    const double a = (s[3 * i] + s[3 * i + 1] + s[3 * i + 2]) / (3.0 * image.samples()[i]);
    const double b = (r[3 * i] + r[3 * i + 1] + r[3 * i + 2]) / (3.0 * reference.samples()[i]);
    total += (a - b) * (a - b) / (b * b + kRelMseEps);
  }
  return total / double(pixels);
}

struct Case {
  std::string scene, integrator;
  uint64_t units;  // spp (pt) or passes (pm) of each seed's render
  std::vector<std::pair<std::string, std::string>> params;
};

constexpr int kSize = 32;           // 32x32 pixels: 1024 independent terms per image
constexpr int kSeeds = 5;           // the "at least 5 seeds"
constexpr uint64_t kReferenceSpp = 4096;

// A converged pt reference per scene, made once. Its own expected relMSE (its
// estimate) is subtracted from every measurement: independent errors add.
struct Reference {
  TileBuffer image;
  double own_rel_mse = 0;
};
const Reference& reference(const std::string& name) {
  static std::map<std::string, Reference> made;
  auto it = made.find(name);
  if (it != made.end()) return it->second;
  auto scene = build(example_scene(name, kSize, kSize));
  Reference ref;
  ref.image = render(scene, "pt", kReferenceSpp, {}, 1234).image;
  ref.own_rel_mse = error_estimate(ref.image).rel_mse;
  return made.emplace(name, std::move(ref)).first->second;
}

// Over kSeeds seeds: the mean estimate and the mean measured relMSE. The
// ratio of the means is what a user's target rests on.
//
// Where [0.5, 2] comes from: the issue sets it. What it must hold besides the
// estimator's model error: the noise of the two means. Each image's measured
// relMSE and estimate are means over 1024 pixels of independent terms, whose
// relative standard error the test prints (sd/mean of the terms over sqrt of
// 5 x 1024); on these scenes it is 2-10%, far inside a factor 2. Heavy tails
// (caustics through glass and water seen in few samples) are what could push
// a ratio out, and are what the test is for.
void check_estimate(const Case& c) {
  const Reference& ref = reference(c.scene);
  auto scene = build(example_scene(c.scene, kSize, kSize));
  double estimate = 0, measured = 0, low = 0, high = 0;
  std::string per_seed;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const TileBuffer image = render(scene, c.integrator, c.units, c.params, 100 + seed).image;
    const ErrorEstimate e = error_estimate(image);
    const double m = measured_rel_mse(image, ref.image) - ref.own_rel_mse;
    estimate += e.rel_mse / kSeeds;
    low += e.rel_mse_low / kSeeds;
    high += e.rel_mse_high / kSeeds;
    measured += m / kSeeds;
    char buf[64];
    std::snprintf(buf, sizeof buf, " %.2f", e.rel_mse / m);
    per_seed += buf;
  }
  const double ratio = estimate / measured;
  std::printf("%s %s %llu units: estimate %.3e (95%% interval %.3e..%.3e) / measured %.3e = %.2f (per seed:%s); "
              "reference noise %.1e\n",
              c.scene.c_str(), c.integrator.c_str(), (unsigned long long)c.units, estimate, low, high, measured, ratio,
              per_seed.c_str(), ref.own_rel_mse);
  EXPECT_GE(ratio, 0.5) << c.scene << " " << c.integrator;
  EXPECT_LE(ratio, 2.0) << c.scene << " " << c.integrator;
}

class EstimateMatchesMeasured : public ::testing::TestWithParam<Case> {};

TEST_P(EstimateMatchesMeasured, OverFiveSeeds) { check_estimate(GetParam()); }

INSTANTIATE_TEST_SUITE_P(
    ExampleScenes, EstimateMatchesMeasured,
    ::testing::Values(Case{"cornell", "pt", 64, {}}, Case{"glass", "pt", 64, {}}, Case{"underwater", "pt", 64, {}},
                      Case{"underwater_reverse", "pt", 64, {}},
                      Case{"cornell", "pm", 32, {{"photons_per_pass", "20000"}}},
                      Case{"glass", "pm", 32, {{"photons_per_pass", "20000"}}}),
    [](const auto& info) { return info.param.scene + "_" + info.param.integrator; });

// What the replicas cost in error, measured on a pixel-like integrand: the
// indicator of a disc (an edge, like most pixels' integrands) times a smooth
// shading term, over [0,1)^2, for K interleaved replicas against one long
// sequence (K = 1), at equal sample counts.
double replica_error(uint32_t replicas, uint64_t n, int trials) {
  const double exact = [] {  // by a fine midpoint grid
    double s = 0;
    const int g = 4096;
    for (int i = 0; i < g; ++i)
      for (int j = 0; j < g; ++j) {
        const double x = (i + 0.5) / g, y = (j + 0.5) / g;
        s += ((x - 0.4) * (x - 0.4) + (y - 0.45) * (y - 0.45) < 0.1) * (0.5 + 0.5 * x * y);
      }
    return s / (double(g) * g);
  }();
  double mse = 0;
  for (int t = 0; t < trials; ++t) {
    const uint64_t key = Sampler(t, Stream::Test, 0, 0).scramble_key();
    double sum = 0;
    for (uint64_t i = 0; i < n; ++i) {
      Sampler s = Sampler::resume(replica_key(key, uint32_t(i % replicas)), i / replicas, 0);
      const Vec2f u = s.next_2d();
      const double x = u.x, y = u.y;
      sum += ((x - 0.4) * (x - 0.4) + (y - 0.45) * (y - 0.45) < 0.1) * (0.5 + 0.5 * x * y);
    }
    const double d = sum / double(n) - exact;
    mse += d * d / trials;
  }
  return mse;
}

TEST(ReplicaCost, TheChosenCountCostsLeast) {
  // relMSE of K interleaved replicas over that of one sequence, per spp: the
  // measurement kReplicas is chosen by (snell/tile_buffer.h).
  for (uint64_t n : {16, 64, 256, 1024}) {
    const double one = replica_error(1, n, 2000);
    std::printf("spp %4llu:", (unsigned long long)n);
    for (uint32_t k : {2u, 4u, 8u, 16u, 32u}) std::printf("  K=%-2u %.2fx", k, replica_error(k, n, 2000) / one);
    std::printf("\n");
  }
  // K^(a-1) with a ~ 1.5 for an edge: 2 replicas cost at most 1.6x; 4 cost more.
  for (uint64_t n : {64, 256}) {
    const double one = replica_error(1, n, 2000), chosen = replica_error(kReplicas, n, 2000);
    EXPECT_LT(chosen / one, 1.6) << n;
    EXPECT_LT(chosen, replica_error(2 * kReplicas, n, 2000)) << n;
  }
}

// The stop rule of open-ended renders.
TEST(NextRound, DoublesUntilTrustedThenAimsAtTheTarget) {
  RoundState s;
  s.max = 1 << 20;
  s.target_rel_mse = 1e-4;
  EXPECT_EQ(next_round(s), 1u);  // nothing done: one unit
  s.done = 1;
  EXPECT_EQ(next_round(s), 1u);
  s.done = 8;
  EXPECT_EQ(next_round(s), 8u);  // doubling up to kMinTrustedSamples (16)
  s.done = 16;
  s.rel_mse = 4e-4;              // 4x the target: at rate 1, 64 units in all
  EXPECT_EQ(next_round(s), 16u);  // but a round at most doubles
  s.done = 32;
  s.rel_mse = 2e-4;
  EXPECT_EQ(next_round(s), 32u);
  s.rel_mse = 1.5e-4;            // 48 units at rate 1
  EXPECT_EQ(next_round(s), 16u);
  s.rel_mse = 1e-4;
  EXPECT_EQ(next_round(s), 0u);  // at the target: stop
  s.rel_mse = 0.5e-4;
  s.done = 8;
  EXPECT_EQ(next_round(s), 8u);  // under the target, but not trusted yet
}

TEST(NextRound, MeasuredRateAimsCloser) {
  RoundState s;
  s.max = 1 << 20;
  s.target_rel_mse = 1e-4;
  s.previous_done = 16;
  s.previous_rel_mse = 16e-4;
  s.done = 32;
  s.rel_mse = 4e-4;  // relMSE ~ n^-2 measured: 64 units reach the target
  EXPECT_EQ(next_round(s), 32u);
  s.rel_mse = 1.5e-4;
  s.previous_rel_mse = 6e-4;  // rate 2: sqrt(1.5) x 32 = 39.2 units
  EXPECT_EQ(next_round(s), 8u);
}

TEST(NextRound, TimeLeftCutsTheRound) {
  RoundState s;
  s.max = 1 << 20;
  s.done = 64;
  s.timed = true;
  s.seconds_per_unit = 0.01;
  s.seconds_left = 0.305;
  EXPECT_EQ(next_round(s), 15u);  // half the time left: the next round measures the rate again
  s.seconds_left = 0.025;
  EXPECT_EQ(next_round(s), 3u);   // the last rounds: to the nearest unit
  s.seconds_left = 5;
  EXPECT_EQ(next_round(s), 64u);  // doubling at most
  s.seconds_left = 0.004;
  EXPECT_EQ(next_round(s), 0u);  // not half a unit fits
  s.seconds_left = -1;
  EXPECT_EQ(next_round(s), 0u);  // past the budget
  s.done = s.max;
  s.seconds_left = 5;
  EXPECT_EQ(next_round(s), 0u);
}

// The estimate's arithmetic on known replica sums.
TEST(ReplicaVariance, BatchMeansOfEqualReplicas) {
  double sums[kReplicas];
  // 16 samples, 16 / kReplicas per replica; replica r's samples have channel sum 3 * (1 + r), so
  // its mean of the channel average is 1 + r.
  for (uint32_t r = 0; r < kReplicas; ++r) sums[r] = (16 / kReplicas) * 3.0 * (1 + r);
  double mean = 0, spread = 0;
  for (uint32_t r = 0; r < kReplicas; ++r) mean += (1.0 + r) / kReplicas;
  for (uint32_t r = 0; r < kReplicas; ++r) spread += (1.0 + r - mean) * (1.0 + r - mean);
  EXPECT_NEAR(replica_variance(sums, 16), spread / (kReplicas * (kReplicas - 1.0)), 1e-12);
  EXPECT_EQ(replica_variance(sums, 1), 0.0);  // one replica: no spread to see
}

}  // namespace
}  // namespace snell::test
