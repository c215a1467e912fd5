// Fresnel equations, reflect and refract against closed forms (pbrt-v4 /
// Mitsuba 3 style): an independent double-precision reference written from the
// angle form of the textbook s/p formulas (Hecht, Optics, §4.6), hand values at
// normal incidence, Brewster's angle, the critical angle and grazing
// incidence, reciprocity, and the IOR extremes of issue 2.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "core/fresnel.h"
#include "fresnel_reference.h"

namespace snell {
namespace {

constexpr double kPiD = 3.14159265358979323846;

// The reference reflectance is fresnel_angle_form (fresnel_reference.h); R_s
// alone from the same angle form, for Brewster's angle.
double reference_rs(double cos_i, double n1, double n2) {
  const double ti = std::acos(cos_i), tt = std::asin(n1 / n2 * std::sin(ti));
  const double rs = -std::sin(ti - tt) / std::sin(ti + tt);
  return rs * rs;
}

double deg(double d) { return d * kPiD / 180; }

// The sweep: each IOR pair of issue 2 in both directions, 2000 cosines.
TEST(Fresnel, MatchesIndependentReferenceOverSweep) {
  const float pairs[][2] = {{1, 1.5f}, {1.5f, 1}, {1, 1.33f}, {1.33f, 1},      {1, 2.4f},
                            {1, 10},   {10, 1},   {1, 1.0001f}, {1.0001f, 1}, {1.33f, 1.5f}};
  double worst = 0, worst_near_critical = 0, worst_ratio = 0;
  for (const auto& p : pairs) {
    const double n1 = p[0], n2 = p[1];  // the float values, exactly
    for (int k = 0; k <= 2000; ++k) {
      const float c = float(k) / 2000.0f;
      const double ref = fresnel_angle_form(c, n1, n2);
      const float got = fresnel_dielectric(c, p[0], p[1]);
      ASSERT_TRUE(std::isfinite(got));
      const double ct2 = 1 - (n1 / n2) * (n1 / n2) * (1 - double(c) * c);
      const double err = std::fabs(got - ref);
      const double tol = float_tolerance(c, n1, n2);  // see float_tolerance
      const double cos_t = ct2 > 0 ? std::sqrt(ct2) : 0;
      EXPECT_LE(err, tol) << "n1=" << n1 << " n2=" << n2 << " cos_i=" << c << " ref=" << ref << " got=" << got;
      worst_ratio = std::max(worst_ratio, err / tol);
      if (cos_t > 0.05 || cos_t == 0) worst = std::max(worst, err);
      else worst_near_critical = std::max(worst_near_critical, err);
    }
  }
  std::printf("Fresnel sweep (10 IOR pairs x 2001 cosines): max |F - F_ref| = %.3g where cos_t >= 0.05, %.3g where "
              "cos_t < 0.05 (near a critical angle, or grazing at IOR 1.0001); max error / tolerance = %.2f\n",
              worst, worst_near_critical, worst_ratio);
  RecordProperty("max_abs_error", std::to_string(worst));
}

TEST(Fresnel, NormalIncidenceHandValues) {
  // ((n1 - n2) / (n1 + n2))^2: 0.04 for glass, 0.0200594... for water.
  const double glass = (0.5 / 2.5) * (0.5 / 2.5), water = (0.33 / 2.33) * (0.33 / 2.33);
  const float f_glass = fresnel_dielectric(1, 1, 1.5f), f_glass_in = fresnel_dielectric(1, 1.5f, 1);
  const float f_water = fresnel_dielectric(1, 1, 1.33f), f_water_in = fresnel_dielectric(1, 1.33f, 1);
  std::printf("normal incidence: F(1->1.5) = %.8f (hand 0.04), F(1.5->1) = %.8f, F(1->1.33) = %.8f (hand %.8f), F(1.33->1) = %.8f\n",
              f_glass, f_glass_in, f_water, water, f_water_in);
  // 1e-7: a few ulp of values near 0.04 after rounding the IOR to float.
  EXPECT_NEAR(f_glass, glass, 1e-7);
  EXPECT_NEAR(f_glass_in, glass, 1e-7);
  EXPECT_NEAR(f_water, water, 1e-7);
  EXPECT_NEAR(f_water_in, water, 1e-7);
}

TEST(Fresnel, BrewsterAngleHasNoParallelReflection) {
  for (const double n2 : {1.5, 1.33, 2.4, 10.0}) {
    for (const bool inside : {false, true}) {
      const double a = inside ? n2 : 1, b = inside ? 1 : n2;
      const double theta_b = std::atan(b / a);  // tan(theta_B) = n_t / n_i
      const float c = float(std::cos(theta_b));
      const float f = fresnel_dielectric(c, float(a), float(b));
      // At Brewster's angle r_p = 0, so F = R_s / 2, and r_s = (n1^2 - n2^2) / (n1^2 + n2^2).
      const double rs_hand = (a * a - b * b) / (a * a + b * b);
      const double half_rs = 0.5 * rs_hand * rs_hand;
      const double half_rs_at_c = 0.5 * reference_rs(c, a, b);  // at the float cosine actually passed
      std::printf("Brewster %5.2f->%5.2f at %.4f deg: F = %.8f, R_s/2 there = %.8f (hand R_s/2 at the exact angle %.8f)\n",
                  a, b, theta_b * 180 / kPiD, f, half_rs_at_c, half_rs);
      // The hand value and the angle-form reference agree at the exact angle (double rounding only).
      EXPECT_NEAR(0.5 * reference_rs(std::cos(theta_b), a, b), half_rs, 1e-12);
      // F - R_s / 2 = R_p / 2, which vanishes at theta_B and grows only
      // quadratically with the float rounding of cos(theta_B); 2e-6 is the
      // sweep's float tolerance. (R_s itself moves linearly with that
      // rounding: 1.5e-6 at 10 -> 1, whose Brewster angle 5.7 deg has a cosine
      // near 1, so F is compared with R_s / 2 at the cosine passed.)
      EXPECT_NEAR(f, half_rs_at_c, 2e-6);
    }
  }
}

TEST(Fresnel, TotalInternalReflectionPastCriticalAngle) {
  // Glass to air (relative IOR 1/1.5): critical angle asin(1/1.5) = 41.8103 deg.
  const double critical = std::asin(1 / 1.5) * 180 / kPiD;
  EXPECT_NEAR(critical, 41.81, 0.001);
  const float before = fresnel_dielectric(float(std::cos(deg(41.80))), 1.5f, 1);
  const float past = fresnel_dielectric(float(std::cos(deg(41.82))), 1.5f, 1);
  const float near_before = fresnel_dielectric(float(std::cos(deg(critical - 1e-3))), 1.5f, 1);
  float cos_t = -1;
  const float far_past = fresnel_dielectric(float(std::cos(deg(60))), 1.5f, 1, &cos_t);
  std::printf("TIR 1.5->1: critical %.4f deg; F(41.80) = %.6f (ref %.6f), F(crit - 0.001) = %.6f, F(41.82) = %.6f, F(60) = %.6f\n",
              critical, before, fresnel_angle_form(std::cos(deg(41.80)), 1.5, 1), near_before, past, far_past);
  EXPECT_LT(before, 1.0f);
  EXPECT_NEAR(before, fresnel_angle_form(float(std::cos(deg(41.80))), 1.5, 1), 1e-4);  // steep there: see the sweep
  EXPECT_LT(near_before, 1.0f);
  EXPECT_EQ(past, 1.0f);
  EXPECT_EQ(far_past, 1.0f);
  EXPECT_EQ(cos_t, 0.0f);
  // Continuity into TIR: F rises to 1 at the critical angle.
  EXPECT_GT(near_before, 0.9f);
  // No TIR from the other side: F(1 -> 1.5) < 1 at every angle short of 90 deg.
  EXPECT_LT(fresnel_dielectric(float(std::cos(deg(89.9))), 1, 1.5f), 1.0f);
}

TEST(Fresnel, GrazingIncidenceIsFiniteAndNearOne) {
  const float pairs[][2] = {{1, 1.5f}, {1, 1.33f}, {1, 10}, {1, 1.0001f}, {1.5f, 1}, {1.0001f, 1}};
  for (const auto& p : pairs) {
    for (const float c : {1e-7f, 1e-6f, 0.0f}) {
      float cos_t = -1;
      const float f = fresnel_dielectric(c, p[0], p[1], &cos_t);
      const double ref = fresnel_angle_form(c, p[0], p[1]);
      std::printf("grazing %.4f->%.4f cos_i=%.0e: F = %.9f (ref %.9f), cos_t = %.6f\n", p[0], p[1], c, f, ref,
                  cos_t);
      EXPECT_TRUE(std::isfinite(f));
      EXPECT_TRUE(std::isfinite(cos_t));
      EXPECT_LE(f, 1.0f);
      // 1 - F falls linearly with cos_i, with a slope of order 1 / cos_t: at
      // cos_i <= 1e-6 that is 1 - 2e-5 for IOR 10 and 1 - 3e-4 for 1.0001,
      // whose cos_t is only 0.014. So F > 0.999, and it matches the reference
      // within the sweep's tolerance.
      EXPECT_GT(f, 0.999f);
      EXPECT_NEAR(f, ref, float_tolerance(c, p[0], p[1]));
    }
  }
}

TEST(Fresnel, TransmittanceIsReciprocal) {
  // T = 1 - F is the same for light going 1 -> n at theta_i and n -> 1 at the
  // matching refracted angle theta_t (Stokes relations). Both cosines must be
  // floats that match: near grazing incidence theta_t sits just inside the
  // critical angle of the way back (for n = 10 within 5e-9 of it in cosine,
  // less than one float ulp), so cos_t is rounded to float first and cos_i is
  // recomputed from it in double, then rounded (a small number, so its
  // rounding moves T by only |dT/dcos_i| * 1e-10).
  double worst = 0, worst_well_conditioned = 0, worst_cos_t = 0;
  int skipped = 0;
  for (const float n2 : {1.5f, 1.33f, 10.0f, 1.0001f, 2.4f}) {
    const double n = n2;
    for (int k = 1; k <= 1000; ++k) {
      const float c0 = float(k) / 1000.0f;
      // cos_t_out obeys Snell's law. It is the square root of 1 - sin^2, whose
      // absolute error ~1.2e-7 becomes 1.2e-7 / (2 cos_t) in cos_t: tolerance
      // 1e-6 + 1.2e-7 / cos_t.
      float cos_t_out = 0;
      fresnel_dielectric(c0, 1, n2, &cos_t_out);
      const double cos_t_exact = std::sqrt(1 - (1 - double(c0) * c0) / (n * n));
      worst_cos_t = std::max(worst_cos_t, std::fabs(cos_t_out - cos_t_exact) * cos_t_exact);
      EXPECT_NEAR(cos_t_out, cos_t_exact, 1e-6 + 1.2e-7 / cos_t_exact) << "n2=" << n2 << " cos_i=" << c0;

      const float ct = float(cos_t_exact);
      const double ci2 = 1 - n * n * (1 - double(ct) * ct);
      if (ci2 <= 0) {  // the rounded cos_t is past the way back's critical angle
        // Only rounding can do that: it moves ct by at most 2^-24 (ct < 1),
        // hence ci^2 = cos_i^2 by at most 2 n^2 ct 2^-24 <= n^2 2^-23. So a
        // skip is allowed only where cos_i^2 is below that: for n = 10,
        // cos_i < 0.0035 (k <= 3); for the other indices no k >= 1.
        EXPECT_LE(double(c0) * c0, n * n * 0x1p-23) << "n2=" << n2 << " cos_i=" << c0 << " skipped";
        ++skipped;
        continue;
      }
      const double ci = std::sqrt(ci2);
      const float c = float(ci);
      const float t_forward = 1 - fresnel_dielectric(c, 1, n2);
      const float t_back = 1 - fresnel_dielectric(ct, n2, 1);
      const double err = std::fabs(t_forward - t_back);
      // Each side carries the sweep's float tolerance, plus the effect of rounding cos_i.
      const double tol = float_tolerance(c, 1, n) + float_tolerance(ct, n, 1) +
                         std::fabs(fresnel_angle_form(c, 1, n) - fresnel_angle_form(ci, 1, n));
      worst = std::max(worst, err);
      if (tol < 1e-5) worst_well_conditioned = std::max(worst_well_conditioned, err);
      EXPECT_NEAR(t_forward, t_back, tol) << "n2=" << n2 << " cos_i=" << c << " cos_t=" << ct;
    }
  }
  std::printf("reciprocity: max |T(1->n, i) - T(n->1, t)| = %.3g overall, %.3g where the float tolerance is < 1e-5 (%d of 5000 angles skipped: float cos_t past the critical angle); max |cos_t - cos_t_ref| * cos_t = %.3g\n",
              worst, worst_well_conditioned, skipped, worst_cos_t);
  // The bound above admits at most three skips (n = 10, k = 1..3); the rest must run.
  EXPECT_LE(skipped, 3);
}

TEST(Fresnel, IorExtremes) {
  // 1 + 1e-4: the interface should be invisible. Normal incidence gives
  // (1e-4 / 2)^2 = 2.5e-9; at 80 degrees F is still ~1e-6.
  double max_f_small = 0;
  for (int k = 1; k <= 1000; ++k) {
    const float c = float(k) / 1000.0f;
    for (const bool inside : {false, true}) {
      const float a = inside ? 1.0001f : 1, b = inside ? 1 : 1.0001f;
      const float f = fresnel_dielectric(c, a, b);
      ASSERT_TRUE(std::isfinite(f));
      EXPECT_NEAR(f, fresnel_angle_form(c, a, b), float_tolerance(c, a, b));  // near grazing the conditioning term dominates
      if (c >= 0.2f) max_f_small = std::max(max_f_small, double(f));
    }
  }
  const float f0 = fresnel_dielectric(1, 1, 1.0001f);
  std::printf("IOR 1+1e-4: F(normal) = %.3g (hand %.3g), max F for cos_i >= 0.2 = %.3g\n", f0,
              std::pow((1.0001f - 1.0) / (1.0001f + 1.0), 2), max_f_small);
  EXPECT_LT(f0, 1e-8);
  // The reference gives 1.45e-6 at cos_i = 0.2 (78 deg) and 2.6e-7 at 0.3:
  // the interface is invisible except at grazing angles.
  EXPECT_LT(max_f_small, 1.5e-6);

  // IOR 10: (9 / 11)^2 = 0.66942 at normal incidence; TIR past asin(0.1) from inside.
  const float f10 = fresnel_dielectric(1, 1, 10), f10_in = fresnel_dielectric(1, 10, 1);
  const float crit_in = float(std::cos(std::asin(0.1)));
  std::printf("IOR 10: F(normal) = %.6f (hand %.6f); inside, F just before/after asin(0.1): %.4f / %.4f\n", f10,
              81.0 / 121.0, fresnel_dielectric(crit_in + 1e-4f, 10, 1),
              fresnel_dielectric(crit_in - 1e-4f, 10, 1));
  EXPECT_NEAR(f10, 81.0 / 121.0, 1e-6);
  EXPECT_NEAR(f10_in, 81.0 / 121.0, 1e-6);
  EXPECT_LT(fresnel_dielectric(crit_in + 1e-4f, 10, 1), 1.0f);
  EXPECT_EQ(fresnel_dielectric(crit_in - 1e-4f, 10, 1), 1.0f);
}

TEST(Fresnel, SchlickClosedForm) {
  // F0 + (1 - F0)(1 - cos)^5 per channel; 1e-6 is a few ulp of values <= 1.
  const Rgb f0(0.04f, 0.5f, 0.95f);
  double worst = 0;
  for (int k = 0; k <= 100; ++k) {
    const float c = float(k) / 100.0f;
    const Rgb f = fresnel_schlick(f0, c);
    for (int i = 0; i < 3; ++i) {
      const double ref = f0[i] + (1 - f0[i]) * std::pow(1.0 - c, 5);
      worst = std::max(worst, std::fabs(f[i] - ref));
      EXPECT_NEAR(f[i], ref, 1e-6);
    }
  }
  EXPECT_EQ(fresnel_schlick(f0, 1).g, 0.5f);
  EXPECT_EQ(fresnel_schlick(f0, 0).g, 1.0f);
  std::printf("Schlick: max |F - closed form| = %.2e over 101 cosines x 3 channels\n", worst);
}

Vec3 random_unit(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  const double z = 1 - 2 * u(rng), phi = 2 * kPiD * u(rng), r = std::sqrt(std::max(0.0, 1 - z * z));
  return {float(r * std::cos(phi)), float(r * std::sin(phi)), float(z)};
}

TEST(Refract, ObeysSnellsLawAndIsUnitLength) {
  std::mt19937_64 rng(7);
  double worst_len = 0, worst_snell = 0, worst_plane = 0;
  int tir = 0, tir_mismatch = 0;
  for (const float eta : {1.5f, 1 / 1.5f, 1.33f, 1 / 1.33f, 10.0f, 0.1f, 1.0001f, 1 / 1.0001f}) {
    double worst_len_eta = 0;
    for (int k = 0; k < 20000; ++k) {
      const Vec3 n = random_unit(rng);  // an arbitrary normal, not only +z
      Vec3 w = random_unit(rng);
      if (dot(w, n) < 0) w = -w;
      // Sines from cross products: sqrt(1 - cos^2) would lose half the digits near normal incidence.
      const double sin_i = length(cross(w, n));
      Vec3 wt;
      const bool ok = refract(w, n, eta, &wt);
      // TIR exactly when sin_i > eta (eta = n_t / n_i); allow 1e-5 of rounding at the boundary.
      if (std::fabs(sin_i - eta) > 1e-5 && ok != (sin_i < eta)) ++tir_mismatch;
      if (!ok) {
        ++tir;
        continue;
      }
      const double cos_t = -double(dot(wt, n)), sin_t = length(cross(wt, n));
      worst_len_eta = std::max(worst_len_eta, std::fabs(double(length(wt)) - 1));
      if (cos_t > 0.01) worst_snell = std::max(worst_snell, std::fabs(sin_i - eta * sin_t));
      // In the plane of incidence, on the other side of n.
      worst_plane = std::max(worst_plane, std::fabs(double(dot(cross(w, n), wt))));
      EXPECT_GT(cos_t, 0);
    }
    std::printf("refract eta %.4f: max ||wt| - 1| = %.2e\n", eta, worst_len_eta);
    worst_len = std::max(worst_len, worst_len_eta);
  }
  std::printf("refract: %d TIR of 160000; max ||wt| - 1| = %.3g, max |sin_i - eta sin_t| = %.3g, max out-of-plane = %.3g\n",
              tir, worst_len, worst_snell, worst_plane);
  EXPECT_EQ(tir_mismatch, 0);
  // wt = -w / eta + n (cos_i / eta - cos_t) is a difference of terms of size
  // 1 / eta; for eta = 0.1 (out of a dense medium) they are ~10 and cancel to
  // a unit vector, so float rounding (~1e-7 relative per term, several terms)
  // leaves ~1e-6 times 10 in the length: 1e-5.
  EXPECT_LT(worst_len, 1e-5);
  // Sines of float unit vectors carry ~1e-7 absolute error, times eta up to 10
  // (cos_t > 0.01 leaves out the exit at grazing angles, where wt is a
  // difference of nearly equal terms): 1e-5.
  EXPECT_LT(worst_snell, 1e-5);
  EXPECT_LT(worst_plane, 1e-5);
}

TEST(Reflect, MirrorsAboutTheNormal) {
  std::mt19937_64 rng(11);
  double worst_len = 0, worst_angle = 0, worst_sum = 0;
  for (int k = 0; k < 100000; ++k) {
    const Vec3 n = random_unit(rng), w = random_unit(rng);
    const Vec3 r = reflect(w, n);
    worst_len = std::max(worst_len, std::fabs(double(length(r)) - 1));
    worst_angle = std::max(worst_angle, std::fabs(double(dot(r, n)) - dot(w, n)));
    // r + w = 2 (w . n) n: the tangential parts cancel.
    const Vec3 s = r + w - n * (2 * dot(w, n));
    worst_sum = std::max(worst_sum, double(length(s)));
  }
  std::printf("reflect: max ||r| - 1| = %.3g, max |r.n - w.n| = %.3g, max |r + w - 2(w.n)n| = %.3g\n", worst_len,
              worst_angle, worst_sum);
  EXPECT_LT(worst_len, 1e-6);
  EXPECT_LT(worst_angle, 1e-6);
  EXPECT_LT(worst_sum, 1e-6);
}

}  // namespace
}  // namespace snell
