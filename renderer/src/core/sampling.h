// Warps from the unit square to directions and points, with their densities,
// and discrete distributions by weight.
#pragma once

#include <vector>

#include "core/math.h"
#include "core/sampler.h"

namespace snell {

// cos and sin of a in [-pi/4, pi/4] by their Taylor polynomials to degree 8
// and 9: the first omitted terms are below 3.2e-9 there, under float
// precision, and libm's sincosf was 6% of path-tracing time.
inline Vec2f cos_sin_quarter(float a) {
  const float a2 = a * a;
  const float c = 1 + a2 * (-1.0f / 2 + a2 * (1.0f / 24 + a2 * (-1.0f / 720 + a2 * (1.0f / 40320))));
  const float s = a * (1 + a2 * (-1.0f / 6 + a2 * (1.0f / 120 + a2 * (-1.0f / 5040 + a2 * (1.0f / 362880)))));
  return {c, s};
}

// cos and sin of 2 pi u for u in [0, 1): the quadrant and the half-quadrant
// exactly, then cos_sin_quarter on the rest (to within 2e-7 of libm). The
// vector kernels repeat it operation for operation, which they could not do
// with libm's cosf and sinf.
inline Vec2f cos_sin_2pi(float u) {
  const float t = 4.0f * u;  // exact: quarter turns
  const float q = std::floor(t);
  const float f = t - q;     // exact: the fraction of the quarter turn
  const bool upper = f >= 0.5f;
  // Within the quarter turn, a in [-pi/4, pi/4) about 0 or about pi/2.
  const Vec2f cs = cos_sin_quarter((upper ? f - 1.0f : f) * (kPi / 2));
  float c = upper ? -cs.y : cs.x, s = upper ? cs.x : cs.y;
  // Rotate by the whole quarter turns.
  const int quadrant = int(q) & 3;
  if (quadrant & 2) c = -c, s = -s;
  if (quadrant & 1) {
    const float c0 = c;
    c = -s;
    s = c0;
  }
  return {c, s};
}

// Concentric map of the square onto the unit disk (Shirley & Chiu 1997). Its
// angle is pi/4 * ratio, or pi/2 minus that, so a quarter-range sin and cos
// suffice.
inline Vec2f sample_disk_concentric(Vec2f u) {
  const float ox = 2.0f * u.x - 1.0f, oy = 2.0f * u.y - 1.0f;
  if (ox == 0 && oy == 0) return {0, 0};
  if (std::fabs(ox) > std::fabs(oy)) {
    const Vec2f cs = cos_sin_quarter((kPi / 4) * (oy / ox));
    return {ox * cs.x, ox * cs.y};
  }
  // theta = pi/2 - a: cos(theta) = sin(a), sin(theta) = cos(a).
  const Vec2f cs = cos_sin_quarter((kPi / 4) * (ox / oy));
  return {oy * cs.y, oy * cs.x};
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

// Discrete distribution by weight, for choosing lights and triangles.
class Distribution1D {
 public:
  Distribution1D() = default;
  explicit Distribution1D(const std::vector<double>& weights);
  bool empty() const { return cdf_.empty(); }
  // Index for u in [0, 1), the probability of that index, and u remapped to
  // [0, 1) within the chosen entry so it can be used again.
  int sample(float u, float* probability, float* u_remapped) const;
  float probability(int index) const { return pmf_[index]; }
  double total() const { return total_; }
  size_t bytes() const { return cdf_.capacity() * sizeof(float) + pmf_.capacity() * sizeof(float); }

 private:
  std::vector<float> cdf_, pmf_;
  double total_ = 0;
};

}  // namespace snell
