// Material kinds by name: the one place a material is registered.
#pragma once

#include <memory>

#include "materials/material.h"
#include "scene.pb.h"

namespace snell {

// Build the material a validated description asks for (defaults applied).
std::unique_ptr<Material> make_material(const v1::Material& description);

}  // namespace snell
