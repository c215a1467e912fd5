#include "integrators/registry.h"

#include "integrators/path.h"
#include "integrators/photon.h"

namespace snell {
namespace {

template <class T>
std::unique_ptr<Renderer> make(std::shared_ptr<const Scene> scene, const v1::Integrator& config) {
  return std::make_unique<T>(std::move(scene), config);
}

}  // namespace

const std::vector<IntegratorEntry>& integrators() {
  static const std::vector<IntegratorEntry> entries = {
      {"pt", make<PathTracer>},
      {"pm", make<PhotonMapper>},
  };
  return entries;
}

const IntegratorEntry& find_integrator(const std::string& name) {
  for (const auto& e : integrators())
    if (e.name == name) return e;
  throw InputError("integrator", "unknown integrator '" + name + "' (known: " + integrator_names() + ")");
}

const google::protobuf::FieldDescriptor* integrator_field(const std::string& name) {
  const auto* field = v1::Integrator::descriptor()->FindFieldByName(name);
  return field && field->containing_oneof() ? field : nullptr;
}

google::protobuf::Message* integrator_params(v1::Integrator& config, const std::string& name) {
  const auto* field = integrator_field(name);
  if (!field) throw InputError("integrator", "unknown integrator '" + name + "' (known: " + integrator_names() + ")");
  return config.GetReflection()->MutableMessage(&config, field);
}

const v1::IntegratorFacts& integrator_facts(const std::string& name) {
  const auto* field = integrator_field(name);
  if (!field) throw InputError("integrator", "unknown integrator '" + name + "' (known: " + integrator_names() + ")");
  return field->options().GetExtension(v1::integrator);
}

std::string integrator_names() {
  std::string known;
  for (const auto& e : integrators()) known += (known.empty() ? "" : ", ") + e.name;
  return known;
}

}  // namespace snell
