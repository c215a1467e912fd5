#include "materials/rough_conductor.h"

#include "core/fresnel.h"
#include "core/sampling.h"

namespace snell {
namespace {

// The lobe is two-sided: evaluate with wo in the upper hemisphere.
Vec3 to_upper(Vec3 w, bool flip) { return flip ? Vec3{w.x, w.y, -w.z} : w; }

}  // namespace

float RoughConductor::distribution(Vec3 m) const {
  if (m.z <= 0) return 0;
  const float a2 = alpha_ * alpha_;
  // cos^2 (a^2 - 1) + 1 written without the cancellation near the normal,
  // which at alpha = 0.001 put D off by 12% (test_bsdf).
  const float d = a2 * (m.z * m.z) + (m.x * m.x + m.y * m.y);
  return a2 / (kPi * d * d);
}

float RoughConductor::lambda(Vec3 w) const {
  const float c2 = w.z * w.z;
  if (c2 <= 0) return kInf;
  const float tan2 = std::max(0.0f, 1.0f - c2) / c2;
  return 0.5f * (std::sqrt(1.0f + alpha_ * alpha_ * tan2) - 1.0f);
}

Vec3 RoughConductor::sample_visible_normal(Vec3 wo, Vec2f u) const {
  // Stretch the view direction so the microsurface becomes a hemisphere.
  const Vec3 vh = normalize(Vec3{alpha_ * wo.x, alpha_ * wo.y, wo.z});
  // Orthonormal basis around it.
  const float len_sq = vh.x * vh.x + vh.y * vh.y;
  const Vec3 t1 = len_sq > 0 ? Vec3{-vh.y, vh.x, 0} / std::sqrt(len_sq) : Vec3{1, 0, 0};
  const Vec3 t2 = cross(vh, t1);
  // Sample the projected half disk.
  const float r = std::sqrt(u.x);
  const Vec2f phi = cos_sin_2pi(u.y);  // the vector kernels repeat it bit for bit
  const float p1 = r * phi.x;
  const float s = 0.5f * (1.0f + vh.z);
  const float p2 = (1.0f - s) * safe_sqrt(1.0f - p1 * p1) + s * r * phi.y;
  // Reproject onto the hemisphere and unstretch.
  const Vec3 nh = t1 * p1 + t2 * p2 + vh * safe_sqrt(1.0f - p1 * p1 - p2 * p2);
  // A normal on the horizon has D = 0, so sample() rejects it by its pdf.
  return normalize(Vec3{alpha_ * nh.x, alpha_ * nh.y, std::max(0.0f, nh.z)});
}

Rgb RoughConductor::eval(Vec3 wo, Vec3 wi) const {
  if (!same_hemisphere(wo, wi)) return {};
  const bool flip = wo.z < 0;
  wo = to_upper(wo, flip);
  wi = to_upper(wi, flip);
  Vec3 m = wo + wi;
  if (length_sq(m) == 0) return {};
  m = normalize(m);
  const float g2 = 1.0f / (1.0f + lambda(wo) + lambda(wi));
  const Rgb f = fresnel_schlick(reflectance_, std::max(0.0f, dot(wo, m)));
  return f * (distribution(m) * g2 / (4.0f * wo.z * wi.z));
}

float RoughConductor::pdf(Vec3 wo, Vec3 wi) const {
  if (!same_hemisphere(wo, wi)) return 0;
  const bool flip = wo.z < 0;
  wo = to_upper(wo, flip);
  wi = to_upper(wi, flip);
  Vec3 m = wo + wi;
  if (length_sq(m) == 0) return 0;
  m = normalize(m);
  // Visible-normal density D_wo(m) = G1(wo) max(0, wo.m) D(m) / cos(wo), and
  // the reflection Jacobian 1 / (4 wo.m).
  const float g1 = 1.0f / (1.0f + lambda(wo));
  return g1 * distribution(m) / (4.0f * wo.z);
}

std::optional<BsdfSample> RoughConductor::sample(Vec3 wo, float, Vec2f u) const {
  if (wo.z == 0) return std::nullopt;
  const bool flip = wo.z < 0;
  const Vec3 wo_up = to_upper(wo, flip);
  const Vec3 m = sample_visible_normal(wo_up, u);
  const Vec3 wi_up = reflect(wo_up, m);
  if (wi_up.z <= 0) return std::nullopt;  // reflected below the surface: the sample carries no energy
  const float pdf_value = pdf(wo_up, wi_up);
  if (!(pdf_value > 0)) return std::nullopt;
  // f cos / pdf reduces to F G2 / G1(wo).
  const float g1 = 1.0f / (1.0f + lambda(wo_up));
  const float g2 = 1.0f / (1.0f + lambda(wo_up) + lambda(wi_up));
  const Rgb weight = fresnel_schlick(reflectance_, std::max(0.0f, dot(wo_up, m))) * (g2 / g1);
  return BsdfSample{weight, to_upper(wi_up, flip), pdf_value, kReflection | kGlossy, 1.0f};
}

}  // namespace snell
