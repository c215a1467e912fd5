// Smooth conductor: a mirror.
//
// | parameter   | type | default            | meaning                                     |
// |-------------|------|--------------------|---------------------------------------------|
// | reflectance | rgb  | [0.95, 0.95, 0.95] | reflectance at normal incidence (Schlick)   |
//
// Two-sided. A delta distribution: it has one specular branch.
#pragma once

#include "materials/material.h"

namespace snell {

class Conductor final : public Material {
 public:
  explicit Conductor(Rgb reflectance) : reflectance_(reflectance) {}
  std::string_view kind() const override { return "conductor"; }
  MaterialParams params() const override { return {MaterialKind::Conductor, reflectance_}; }
  bool is_specular() const override { return true; }
  Rgb eval(Vec3, Vec3) const override { return {}; }
  float pdf(Vec3, Vec3) const override { return 0; }
  std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const override;
  int specular_branches(Vec3 wo, SpecularBranch out[2]) const override;

 private:
  Rgb reflectance_;
};

}  // namespace snell
