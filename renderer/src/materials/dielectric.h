// Smooth dielectric interface: glass, or a water surface.
//
// | parameter    | type  | default | meaning                                      |
// |--------------|-------|---------|----------------------------------------------|
// | ior          | float | 1.5     | index of refraction behind the surface       |
// | exterior_ior | float | 1       | index of refraction in front of the surface  |
//
// "Front" is the side the geometric normal points to. One interface carries
// both media, so water over a floor is a single surface with ior 1.33.
#pragma once

#include "materials/material.h"

namespace snell {

class Dielectric final : public Material {
 public:
  Dielectric(float interior_ior, float exterior_ior) : interior_(interior_ior), exterior_(exterior_ior) {}
  std::string_view kind() const override { return "dielectric"; }
  MaterialParams params() const override { return {MaterialKind::Dielectric, Rgb(1), 0, interior_, exterior_}; }
  bool is_specular() const override { return true; }
  Rgb eval(Vec3, Vec3) const override { return {}; }
  float pdf(Vec3, Vec3) const override { return 0; }
  // Chooses reflection with probability F: Russian roulette on Fresnel.
  std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const override;
  // Reflection (share F) and refraction (share 1 - F), or reflection alone
  // under total internal reflection.
  int specular_branches(Vec3 wo, SpecularBranch out[2]) const override;

 private:
  float interior_, exterior_;
};

}  // namespace snell
