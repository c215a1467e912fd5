#include "materials/dielectric.h"

#include "core/fresnel.h"

namespace snell {

int Dielectric::specular_branches(Vec3 wo, SpecularBranch out[2]) const {
  if (wo.z == 0) return 0;
  // Indices on wo's side and on the other side of the interface.
  const bool front = wo.z > 0;
  const float eta_o = front ? exterior_ : interior_;
  const float eta_other = front ? interior_ : exterior_;
  const float fresnel = fresnel_dielectric(abs_cos_theta(wo), eta_o, eta_other);

  const Vec3 reflected{-wo.x, -wo.y, wo.z};
  out[0] = SpecularBranch{reflected, Rgb(fresnel), fresnel, kReflection | kSpecular, 1.0f};
  Vec3 refracted;
  const Vec3 n{0, 0, front ? 1.0f : -1.0f};
  if (fresnel >= 1.0f || !refract(wo, n, eta_other / eta_o, &refracted)) {
    // Total internal reflection: everything reflects.
    out[0].weight = Rgb(1.0f);
    out[0].fresnel_share = 1.0f;
    return 1;
  }
  out[1] = SpecularBranch{refracted, Rgb(1.0f - fresnel), 1.0f - fresnel, kTransmission | kSpecular, eta_o / eta_other};
  return 2;
}

std::optional<BsdfSample> Dielectric::sample(Vec3 wo, float u_lobe, Vec2f) const {
  SpecularBranch b[2];
  const int n = specular_branches(wo, b);
  if (n == 0) return std::nullopt;
  const int pick = (n == 2 && u_lobe >= b[0].fresnel_share) ? 1 : 0;
  const SpecularBranch& chosen = b[pick];
  // Weight over choice probability: F / F and (1 - F) / (1 - F).
  return BsdfSample{chosen.weight / chosen.fresnel_share, chosen.wi, chosen.fresnel_share, chosen.lobe,
                    chosen.eta_ratio};
}

}  // namespace snell
