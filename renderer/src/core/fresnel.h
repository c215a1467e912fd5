// Fresnel equations for a smooth dielectric interface and Schlick's
// approximation for conductors.
#pragma once

#include "core/math.h"

namespace snell {

// Unpolarised Fresnel reflectance for light arriving at cos_i (> 0) from the
// medium with index eta_i onto one with index eta_t. Returns 1 under total
// internal reflection. cos_t receives the cosine of the refracted direction.
inline float fresnel_dielectric(float cos_i, float eta_i, float eta_t, float* cos_t_out = nullptr) {
  cos_i = clamp(cos_i, 0.0f, 1.0f);
  const float eta = eta_i / eta_t;
  const float sin2_t = eta * eta * std::max(0.0f, 1.0f - cos_i * cos_i);
  if (sin2_t >= 1.0f) {
    if (cos_t_out) *cos_t_out = 0;
    return 1.0f;
  }
  const float cos_t = safe_sqrt(1.0f - sin2_t);
  if (cos_t_out) *cos_t_out = cos_t;
  const float r_parl = (eta_t * cos_i - eta_i * cos_t) / (eta_t * cos_i + eta_i * cos_t);
  const float r_perp = (eta_i * cos_i - eta_t * cos_t) / (eta_i * cos_i + eta_t * cos_t);
  return 0.5f * (r_parl * r_parl + r_perp * r_perp);
}

inline Rgb fresnel_schlick(Rgb f0, float cos_i) {
  const float m = clamp(1.0f - cos_i, 0.0f, 1.0f);
  const float m5 = (m * m) * (m * m) * m;
  return f0 + (Rgb(1.0f) - f0) * m5;
}

// Mirror reflection of w about n (w points away from the surface).
inline Vec3 reflect(Vec3 w, Vec3 n) { return -w + n * (2.0f * dot(w, n)); }

// Refraction of w (pointing away from the surface, on the side of n) through an
// interface with relative index eta = eta_t / eta_i. False under total internal reflection.
inline bool refract(Vec3 w, Vec3 n, float eta, Vec3* wt) {
  const float cos_i = dot(n, w);
  const float sin2_t = std::max(0.0f, 1.0f - cos_i * cos_i) / (eta * eta);
  if (sin2_t >= 1.0f) return false;
  const float cos_t = safe_sqrt(1.0f - sin2_t);
  *wt = -w / eta + n * (cos_i / eta - cos_t);
  return true;
}

}  // namespace snell
