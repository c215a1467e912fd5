#include "materials/conductor.h"

#include "core/fresnel.h"

namespace snell {

int Conductor::specular_branches(Vec3 wo, SpecularBranch out[2]) const {
  if (wo.z == 0) return 0;
  const Vec3 wi{-wo.x, -wo.y, wo.z};
  out[0] = SpecularBranch{wi, fresnel_schlick(reflectance_, abs_cos_theta(wo)), 1.0f, kReflection | kSpecular, 1.0f};
  return 1;
}

std::optional<BsdfSample> Conductor::sample(Vec3 wo, float, Vec2f) const {
  SpecularBranch b[2];
  if (specular_branches(wo, b) == 0) return std::nullopt;
  return BsdfSample{b[0].weight, b[0].wi, 1.0f, b[0].lobe, 1.0f};
}

}  // namespace snell
