// Integrators by name: the one place an integrator is registered. Its name, its
// parameter message and its facts (unit, pass-major, summary) are its field of
// the Integrator oneof in scene.proto and that field's (integrator) option; the
// registry adds only the C++ class that renders it.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <google/protobuf/message.h>

#include "snell/render.h"

namespace snell {

struct IntegratorEntry {
  std::string name;  // its field of the Integrator oneof: "pt", "pm"
  std::function<std::unique_ptr<Renderer>(std::shared_ptr<const Scene>, const v1::Integrator&)> create;
};

const std::vector<IntegratorEntry>& integrators();
// Throws InputError("integrator", ...) for a name that is not registered.
const IntegratorEntry& find_integrator(const std::string& name);
// The integrator's field of the Integrator oneof (null when there is none).
const google::protobuf::FieldDescriptor* integrator_field(const std::string& name);
// The parameter message of integrator `name` inside config (created when absent).
google::protobuf::Message* integrator_params(v1::Integrator& config, const std::string& name);

}  // namespace snell
