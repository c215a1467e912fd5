// Integrators by name: the one place an integrator is registered.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <google/protobuf/message.h>

#include "snell/render.h"

namespace snell {

struct IntegratorEntry {
  std::string name;     // as in the Integrator oneof: "pt", "pm"
  std::string summary;  // one line for --help
  // The parameter message of this integrator inside an Integrator config.
  std::function<google::protobuf::Message*(v1::Integrator&)> params;
  std::function<std::unique_ptr<Renderer>(std::shared_ptr<const Scene>, const v1::Integrator&)> create;
};

const std::vector<IntegratorEntry>& integrators();
// Throws InputError("integrator", ...) for a name that is not registered.
const IntegratorEntry& find_integrator(const std::string& name);

}  // namespace snell
