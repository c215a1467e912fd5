// Lambertian reflector.
//
// | parameter   | type | default         | meaning                    |
// |-------------|------|-----------------|----------------------------|
// | reflectance | rgb  | [0.8, 0.8, 0.8] | albedo, each channel [0,1] |
//
// Two-sided: the side wo is on reflects.
#pragma once

#include "materials/material.h"

namespace snell {

class Diffuse final : public Material {
 public:
  explicit Diffuse(Rgb reflectance) : reflectance_(reflectance) {}
  std::string_view kind() const override { return "diffuse"; }
  bool is_specular() const override { return false; }
  Rgb eval(Vec3 wo, Vec3 wi) const override;
  float pdf(Vec3 wo, Vec3 wi) const override;
  std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const override;

 private:
  Rgb reflectance_;
};

}  // namespace snell
