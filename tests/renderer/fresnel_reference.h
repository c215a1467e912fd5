// Shared by the renderer tests: an independent double-precision Fresnel
// reference (the angle form), the cosine-form reflectance in double, and the
// float tolerance it gives for comparing the renderer's fresnel_dielectric
// with a double reference.
#pragma once

#include <algorithm>
#include <cmath>

namespace snell {

// Reference unpolarised reflectance from the angle form of the s/p formulas
// (Hecht, Optics, §4.6):
//   r_s = -sin(ti - tt) / sin(ti + tt),  r_p = tan(ti - tt) / tan(ti + tt),
// with Snell's law n1 sin ti = n2 sin tt, for light arriving at cos_i from the
// medium of index n1 onto one of n2. It uses angles, not the cosine form the
// renderer uses, so the two share no algebra; test_fresnel.cpp checks the
// renderer's fresnel_dielectric against it, and the integrator tests take
// their expected values from it. At normal incidence both ratios are 0/0;
// their limit is ((n1 - n2) / (n1 + n2))^2.
inline double fresnel_angle_form(double cos_i, double n1, double n2) {
  cos_i = std::clamp(cos_i, 0.0, 1.0);
  const double ti = std::acos(cos_i);
  const double sin_t = n1 / n2 * std::sin(ti);
  if (sin_t >= 1) return 1;  // total internal reflection
  const double tt = std::asin(sin_t);
  if (ti < 1e-6) {
    const double r = (n1 - n2) / (n1 + n2);
    return r * r;
  }
  const double rs = -std::sin(ti - tt) / std::sin(ti + tt);
  const double rp = std::tan(ti - tt) / std::tan(ti + tt);
  return 0.5 * (rs * rs + rp * rp);
}

// The cosine form as a function of cos_t^2, only to measure how sensitive F is
// to rounding in cos_t^2 (for the tolerance, never as the reference).
inline double fresnel_from_cos_t2(double cos_i, double n1, double n2, double cos_t2) {
  if (cos_t2 <= 0) return 1;
  const double ct = std::sqrt(cos_t2);
  const double rs = (n1 * cos_i - n2 * ct) / (n1 * cos_i + n2 * ct);
  const double rp = (n2 * cos_i - n1 * ct) / (n2 * cos_i + n1 * ct);
  return 0.5 * (rs * rs + rp * rp);
}

// Tolerance for comparing the float fresnel_dielectric with the reference.
// Float rounding enters mainly through cos_t^2 = 1 - (n1/n2)^2 (1 - cos_i^2),
// computed from a few products: an absolute error of about 2^-23 = 1.2e-7
// times (n1/n2)^2, which multiplies the rounded 1 - cos_i^2. F depends steeply on cos_t near the critical angle and, for nearly
// matched indices (1.0001), near grazing incidence, where cos_t^2 ~ 2e-4 is a
// small difference of numbers near 1. So the tolerance is 2e-6 absolute (about
// 30 ulp of 1) plus twice the change of F when cos_t^2 moves by that much
// either way: the conditioning of the problem in float, not a property of the code.
inline double float_tolerance(double cos_i, double n1, double n2) {
  const double eta2 = (n1 / n2) * (n1 / n2);
  const double ct2 = 1 - eta2 * (1 - cos_i * cos_i), d = 0x1p-23 * std::max(1.0, eta2);
  const double f = fresnel_from_cos_t2(cos_i, n1, n2, ct2);
  const double cond = std::max(std::fabs(fresnel_from_cos_t2(cos_i, n1, n2, ct2 + d) - f),
                               std::fabs(fresnel_from_cos_t2(cos_i, n1, n2, ct2 - d) - f));
  return 2e-6 + 2 * cond;
}

}  // namespace snell
