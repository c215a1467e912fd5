#include "materials/diffuse.h"

#include "core/sampling.h"

namespace snell {

Rgb Diffuse::eval(Vec3 wo, Vec3 wi) const {
  if (!same_hemisphere(wo, wi)) return {};
  return reflectance_ * kInvPi;
}

float Diffuse::pdf(Vec3 wo, Vec3 wi) const {
  if (!same_hemisphere(wo, wi)) return 0;
  return cosine_hemisphere_pdf(abs_cos_theta(wi));
}

std::optional<BsdfSample> Diffuse::sample(Vec3 wo, float, Vec2f u) const {
  if (wo.z == 0) return std::nullopt;
  Vec3 wi = sample_cosine_hemisphere(u);
  if (wo.z < 0) wi.z = -wi.z;
  const float pdf = cosine_hemisphere_pdf(abs_cos_theta(wi));
  if (pdf <= 0) return std::nullopt;
  // f * cos / pdf = (R / pi) * cos / (cos / pi) = R
  return BsdfSample{reflectance_, wi, pdf, kReflection | kDiffuse, 1.0f};
}

}  // namespace snell
