// Rough conductor: GGX microfacets (Walter et al. 2007) with height-correlated
// Smith masking, sampled through the visible normals (Heitz 2018).
//
// | parameter   | type  | default            | meaning                                   |
// |-------------|-------|--------------------|-------------------------------------------|
// | reflectance | rgb   | [0.95, 0.95, 0.95] | reflectance at normal incidence (Schlick) |
// | roughness   | float | 0.2                | GGX alpha, in [0.001, 1]                  |
//
// Two-sided. This is the glossy lobe: paths split at it like at a diffuse hit.
#pragma once

#include "materials/material.h"

namespace snell {

class RoughConductor final : public Material {
 public:
  RoughConductor(Rgb reflectance, float alpha) : reflectance_(reflectance), alpha_(alpha) {}
  std::string_view kind() const override { return "rough_conductor"; }
  MaterialParams params() const override { return {MaterialKind::RoughConductor, reflectance_, alpha_}; }
  bool is_specular() const override { return false; }
  Rgb eval(Vec3 wo, Vec3 wi) const override;
  float pdf(Vec3 wo, Vec3 wi) const override;
  std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const override;

  // Exposed for tests.
  float distribution(Vec3 m) const;  // D(m), m in the upper hemisphere
  float lambda(Vec3 w) const;        // Smith's Lambda
  Vec3 sample_visible_normal(Vec3 wo_upper, Vec2f u) const;

 private:
  Rgb reflectance_;
  float alpha_;
};

}  // namespace snell
