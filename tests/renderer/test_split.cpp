// divide_split_budget: the first bounce's ray budget shared between the
// reflected and refracted branch of a dielectric (issue 2). Counts add up to
// the budget, TIR keeps it whole, a branch expected to get under one ray is
// traced with that probability and reweighted, and the estimator is unbiased:
// E_u[1{rays >= 1} * weight_scale] = 1 and E_u[rays] = budget * share, by
// integrating over u on a fine grid.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "core/fresnel.h"
#include "integrators/split.h"
#include "materials/dielectric.h"

namespace snell {
namespace {

// u on a midpoint grid of m cells, as floats in [0, 1).
float grid_u(uint32_t j, uint32_t m) { return float((j + 0.5) / m); }

std::vector<float> fresnel_values() {
  std::vector<float> f = {0.0f, 1e-7f, 1e-4f, 1e-3f, 0.0123f, 0.04f, 0.05f, 0.25f, 0.5f, 0.75f, 0.96f, 0.999f, 1 - 6e-8f};
  for (int k = 1; k < 64; ++k) f.push_back(float(k) / 64);
  return f;
}

TEST(SplitBudget, CountsAlwaysSumToTheBudget) {
  uint64_t calls = 0;
  std::vector<float> us = {0.0f, std::nextafter(1.0f, 0.0f)};
  for (uint32_t j = 0; j < 1024; ++j) us.push_back(grid_u(j, 1024));
  for (uint32_t budget = 1; budget <= 64; ++budget)
    for (const float f : fresnel_values())
      for (const float u : us) {
        const float shares[2] = {f, 1 - f};
        BranchBudget out[2];
        divide_split_budget(budget, shares, 2, u, out);
        ++calls;
        ASSERT_EQ(out[0].rays + out[1].rays, budget) << "budget " << budget << " F " << f << " u " << u;
        for (const BranchBudget& b : out) {
          ASSERT_TRUE(std::isfinite(b.weight_scale));
          // A traced branch is scaled up by 1/P >= 1.
          if (b.rays > 0) {
            ASSERT_GE(b.weight_scale, 1.0f);
          }
        }
        // A branch with share 0 is never traced.
        if (f == 0) {
          ASSERT_EQ(out[0].rays, 0u);
        }
      }
  // Large budgets too.
  for (const uint32_t budget : {1000u, 65536u, 1u << 30})
    for (const float f : fresnel_values())
      for (const float u : {0.0f, 0.3f, 0.99999994f}) {
        const float shares[2] = {f, 1 - f};
        BranchBudget out[2];
        divide_split_budget(budget, shares, 2, u, out);
        ++calls;
        ASSERT_EQ(out[0].rays + out[1].rays, budget);
      }
  std::printf("sum: %llu calls (budgets 1..64 and up to 2^30, %zu Fresnel values, 1026 u), counts always sum to the budget\n",
              (unsigned long long)calls, fresnel_values().size());
}

TEST(SplitBudget, TotalInternalReflectionGetsTheWholeBudget) {
  // One branch (TIR at a dielectric, or a mirror): all rays, no reweighting.
  for (const uint32_t budget : {1u, 2u, 4u, 16u, 1000u})
    for (uint32_t j = 0; j < 256; ++j) {
      const float share = 1.0f;
      BranchBudget out[2];
      divide_split_budget(budget, &share, 1, grid_u(j, 256), out);
      ASSERT_EQ(out[0].rays, budget);
      ASSERT_EQ(out[0].weight_scale, 1.0f);
    }
  // The shares a real dielectric reports under TIR (water from below at 60 deg).
  const Dielectric water(1.33f, 1);
  SpecularBranch b[2];
  const int n = water.specular_branches({std::sin(1.047f), 0, -std::cos(1.047f)}, b);
  ASSERT_EQ(n, 1);
  BranchBudget out[2];
  divide_split_budget(8, &b[0].fresnel_share, n, 0.7f, out);
  EXPECT_EQ(out[0].rays, 8u);
  EXPECT_EQ(out[0].weight_scale, 1.0f);
  std::printf("TIR: n = 1 gives rays = budget and weight_scale = 1 for every u\n");
}

TEST(SplitBudget, BranchBelowOneRayIsTracedWithItsExpectedCount) {
  // Budget 4, F = 0.05: the reflected branch expects 0.2 rays. It must get one
  // ray with probability 0.2 (never more) and weight_scale 1 / 0.2 = 5; the
  // refracted branch expects 3.8: 3 or 4 rays, mean 3.8, weight_scale 1.
  // On a midpoint grid of m = 2^20 values of u, the traced fraction equals
  // P up to the one grid cell where floor(0.2 + u) steps: |error| <= 1/m, plus
  // the rounding of 0.05 to float (3e-9).
  const uint32_t m = 1u << 20;
  const float shares[2] = {0.05f, 0.95f};
  uint64_t traced = 0, refracted_rays = 0;
  float scale_seen = 0;
  for (uint32_t j = 0; j < m; ++j) {
    BranchBudget out[2];
    divide_split_budget(4, shares, 2, grid_u(j, m), out);
    ASSERT_LE(out[0].rays, 1u);
    ASSERT_GE(out[1].rays, 3u);
    ASSERT_EQ(out[1].weight_scale, 1.0f);
    if (out[0].rays == 1) {
      ++traced;
      scale_seen = out[0].weight_scale;
      ASSERT_EQ(out[0].weight_scale, scale_seen);
    }
    refracted_rays += out[1].rays;
  }
  const double p = double(traced) / m, mean_refracted = double(refracted_rays) / m;
  std::printf("budget 4, F = 0.05: P(reflected traced) = %.7f (expected 0.2), weight_scale = %.7f (expected 5), refracted mean %.7f rays (expected 3.8)\n",
              p, scale_seen, mean_refracted);
  RecordProperty("p_traced", std::to_string(p));
  EXPECT_NEAR(p, 0.2, 1.0 / m + 1e-8);
  EXPECT_FLOAT_EQ(scale_seen, 5.0f);
  EXPECT_NEAR(mean_refracted, 3.8, 1.0 / m + 1e-8);

  // Budget 1: both branches expect less than one ray (0.3 and 0.7); exactly
  // one of them is traced, each with its probability.
  const float s1[2] = {0.3f, 0.7f};
  uint64_t first = 0;
  for (uint32_t j = 0; j < m; ++j) {
    BranchBudget out[2];
    divide_split_budget(1, s1, 2, grid_u(j, m), out);
    ASSERT_EQ(out[0].rays + out[1].rays, 1u);
    if (out[0].rays) {
      ++first;
      ASSERT_FLOAT_EQ(out[0].weight_scale, 1 / 0.3f);
    } else {
      ASSERT_FLOAT_EQ(out[1].weight_scale, 1 / 0.7f);
    }
  }
  std::printf("budget 1, F = 0.3: P(reflected) = %.7f (expected 0.3)\n", double(first) / m);
  EXPECT_NEAR(double(first) / m, 0.3, 1.0 / m + 1e-7);
}

TEST(SplitBudget, UnbiasedOverU) {
  // For every branch with share s > 0: E_u[1{rays >= 1} * weight_scale] = 1
  // (the branch's estimate, F times the mean of its rays, is reweighted by the
  // inverse probability of being traced) and E_u[rays] = budget * s. On a
  // midpoint grid of m = 2^18 values of u both integrands are step functions
  // in u with a single step (floor(B s + u) takes two values), so the grid
  // integral is exact up to one cell: |error| <= 1/m for E[rays] and
  // <= weight_scale / m = 1 / (B s m) for the indicator; plus float rounding of the shares
  // (1e-7 relative) and of weight_scale (6e-8).
  const uint32_t m = 1u << 18;
  double worst_indicator = 0, worst_rays = 0;
  int cases = 0;
  for (const uint32_t budget : {1u, 2u, 3u, 4u, 7u, 16u, 64u})
    for (const float f : fresnel_values()) {
      if (f == 0) continue;
      const float shares[2] = {f, 1 - f};
      double ind[2] = {0, 0}, rays[2] = {0, 0}, max_scale[2] = {0, 0};
      for (uint32_t j = 0; j < m; ++j) {
        BranchBudget out[2];
        divide_split_budget(budget, shares, 2, grid_u(j, m), out);
        for (int b = 0; b < 2; ++b) {
          if (out[b].rays >= 1) ind[b] += out[b].weight_scale;
          rays[b] += out[b].rays;
          max_scale[b] = std::max(max_scale[b], double(out[b].weight_scale));
        }
      }
      for (int b = 0; b < 2; ++b) {
        const double s = b == 0 ? double(f) : 1 - double(f);
        if (s <= 0) continue;
        const double expected_rays = budget * s;
        // Where B s m < 64 the grid cannot resolve the probability: skip.
        if (expected_rays * m < 64) continue;
        const double e_ind = ind[b] / m, e_rays = rays[b] / m;
        // weight_scale = 1 / (B s) when B s < 1, else the branch is always traced.
        const double tol_ind = (expected_rays < 1 ? 1 / (expected_rays * m) : 0) + 2e-7;
        const double tol_rays = 1.0 / m + budget * 2e-7;
        EXPECT_NEAR(e_ind, 1, tol_ind) << "budget " << budget << " F " << f << " branch " << b;
        EXPECT_NEAR(e_rays, expected_rays, tol_rays) << "budget " << budget << " F " << f << " branch " << b;
        // Report the error relative to the tolerance where the grid is not the limit.
        if (max_scale[b] < 100) worst_indicator = std::max(worst_indicator, std::fabs(e_ind - 1));
        worst_rays = std::max(worst_rays, std::fabs(e_rays - budget * s));
        ++cases;
      }
    }
  std::printf("unbiasedness over %d (budget, F, branch) cases on 2^18 u: max |E[1{rays>=1} scale] - 1| = %.2e (scale < 100), max |E[rays] - B s| = %.2e\n",
              cases, worst_indicator, worst_rays);
  // The skip above drops only shares below 64 / (B 2^18) = 2.4e-4 / B: of the
  // 7 budgets x 75 non-zero F values x 2 branches = 1050 cases, F = 1e-7 (7
  // budgets), F = 1e-4 at budgets 1 and 2, and 1 - F = 6e-8 for F = 1 - 6e-8
  // (7 budgets): 16 skipped, 1034 run.
  EXPECT_GE(cases, 1034);
}

TEST(SplitBudget, WithTheSharesADielectricReports) {
  // The shares straight from Dielectric::specular_branches (F and 1 - F in
  // float, summing to 1 within an ulp) over a range of angles, budget 8.
  const Dielectric glass(1.5f, 1);
  const uint32_t m = 1u << 14;
  int cases = 0;
  for (int k = 0; k < 90; ++k) {
    const float t = float(k) * 3.14159265f / 180;
    for (const bool back : {false, true}) {
      SpecularBranch br[2];
      const int n = glass.specular_branches({std::sin(t), 0, back ? -std::cos(t) : std::cos(t)}, br);
      const float shares[2] = {br[0].fresnel_share, n == 2 ? br[1].fresnel_share : 0.0f};
      double ind[2] = {0, 0};
      for (uint32_t j = 0; j < m; ++j) {
        BranchBudget out[2];
        divide_split_budget(8, shares, n, grid_u(j, m), out);
        ASSERT_EQ(out[0].rays + (n == 2 ? out[1].rays : 0), 8u);
        for (int b = 0; b < n; ++b)
          if (out[b].rays >= 1) ind[b] += out[b].weight_scale;
      }
      for (int b = 0; b < n; ++b) {
        // Shares below 1 / (8 m) may fall between grid points; skip them.
        if (shares[b] * 8.0 * m < 64) continue;
        EXPECT_NEAR(ind[b] / m, 1, 1.0 / (8.0 * shares[b] * m) + 1e-6) << "angle " << k << " branch " << b;
        ++cases;
      }
    }
  }
  std::printf("dielectric shares: %d branches over 0..89 deg both sides, E[1{rays>=1} scale] = 1 within the grid bound\n",
              cases);
  // Every branch runs (no share of glass is below 1 / (8 m) at these angles):
  // 90 angles x 2 branches from outside, and from inside 2 branches at 0..41
  // deg and 1 under total internal reflection at 42..89 deg (critical angle
  // 41.8 deg): 180 + 84 + 48.
  EXPECT_EQ(cases, 312);
}

}  // namespace
}  // namespace snell
