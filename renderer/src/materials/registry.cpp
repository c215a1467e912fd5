#include "materials/registry.h"

#include "materials/conductor.h"
#include "materials/dielectric.h"
#include "materials/diffuse.h"
#include "materials/rough_conductor.h"

namespace snell {
namespace {

Rgb rgb(const google::protobuf::RepeatedField<float>& v) { return {v[0], v[1], v[2]}; }

}  // namespace

std::unique_ptr<Material> make_material(const v1::Material& m) {
  switch (m.kind_case()) {
    case v1::Material::kConductor:
      return std::make_unique<Conductor>(rgb(m.conductor().reflectance()));
    case v1::Material::kRoughConductor:
      return std::make_unique<RoughConductor>(rgb(m.rough_conductor().reflectance()), m.rough_conductor().roughness());
    case v1::Material::kDielectric:
      return std::make_unique<Dielectric>(m.dielectric().ior(), m.dielectric().exterior_ior());
    case v1::Material::kDiffuse:
    case v1::Material::KIND_NOT_SET:
      break;
  }
  return std::make_unique<Diffuse>(rgb(m.diffuse().reflectance()));
}

}  // namespace snell
