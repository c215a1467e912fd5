// Warps from the unit square to directions and points, with their densities.
#pragma once

#include "core/math.h"
#include "core/sampler.h"

namespace snell {

// Concentric map of the square onto the unit disk (Shirley & Chiu 1997).
inline Vec2f sample_disk_concentric(Vec2f u) {
  const float ox = 2.0f * u.x - 1.0f, oy = 2.0f * u.y - 1.0f;
  if (ox == 0 && oy == 0) return {0, 0};
  float r, theta;
  if (std::fabs(ox) > std::fabs(oy)) {
    r = ox;
    theta = (kPi / 4) * (oy / ox);
  } else {
    r = oy;
    theta = kPi / 2 - (kPi / 4) * (ox / oy);
  }
  return {r * std::cos(theta), r * std::sin(theta)};
}

// Cosine-weighted direction about +z; pdf = cos(theta) / pi.
inline Vec3 sample_cosine_hemisphere(Vec2f u) {
  const Vec2f d = sample_disk_concentric(u);
  const float z = safe_sqrt(1.0f - d.x * d.x - d.y * d.y);
  return {d.x, d.y, z};
}
inline float cosine_hemisphere_pdf(float cos_theta) { return std::max(0.0f, cos_theta) * kInvPi; }

inline Vec3 sample_uniform_sphere(Vec2f u) {
  const float z = 1.0f - 2.0f * u.x;
  const float r = safe_sqrt(1.0f - z * z);
  const float phi = 2.0f * kPi * u.y;
  return {r * std::cos(phi), r * std::sin(phi), z};
}
inline constexpr float kUniformSpherePdf = 1.0f / (4.0f * kPi);

// Uniform point on a triangle as barycentrics (b0, b1); b2 = 1 - b0 - b1
// (Heitz 2019, low distortion, keeps stratification).
inline Vec2f sample_uniform_triangle(Vec2f u) {
  float b0, b1;
  if (u.x < u.y) {
    b0 = u.x / 2;
    b1 = u.y - b0;
  } else {
    b1 = u.y / 2;
    b0 = u.x - b1;
  }
  return {b0, b1};
}

// Veach's power heuristic with beta = 2, for two strategies with one sample each.
inline float power_heuristic(float pdf_a, float pdf_b) {
  const float a = pdf_a * pdf_a, b = pdf_b * pdf_b;
  if (std::isinf(a)) return 1.0f;
  return a + b > 0 ? a / (a + b) : 0.0f;
}

}  // namespace snell
