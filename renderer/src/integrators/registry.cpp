#include "integrators/registry.h"

#include "integrators/path.h"
#include "integrators/photon.h"

namespace snell {

const std::vector<IntegratorEntry>& integrators() {
  static const std::vector<IntegratorEntry> entries = {
      {"pt", "path tracer: next-event estimation, MIS, splitting at the first bounce, Russian roulette",
       [](v1::Integrator& c) -> google::protobuf::Message* { return c.mutable_pt(); },
       [](std::shared_ptr<const Scene> s, const v1::Integrator& c) -> std::unique_ptr<Renderer> {
         return std::make_unique<PathTracer>(std::move(s), c);
       }},
      {"pm", "progressive photon mapper (Knaus & Zwicker 2011): a fresh photon map per pass",
       [](v1::Integrator& c) -> google::protobuf::Message* { return c.mutable_pm(); },
       [](std::shared_ptr<const Scene> s, const v1::Integrator& c) -> std::unique_ptr<Renderer> {
         return std::make_unique<PhotonMapper>(std::move(s), c);
       }},
  };
  return entries;
}

const IntegratorEntry& find_integrator(const std::string& name) {
  std::string known;
  for (const auto& e : integrators()) {
    if (e.name == name) return e;
    known += (known.empty() ? "" : ", ") + e.name;
  }
  throw InputError("integrator", "unknown integrator '" + name + "' (known: " + known + ")");
}

}  // namespace snell
