// Integrator configuration: from --param name=value pairs, defaults and checks
// from the (rule) options of the parameter messages, and --help text.
#include <sstream>

#include "integrators/registry.h"
#include "schema/json.h"
#include "schema/rules.h"

namespace snell {
namespace {

using google::protobuf::FieldDescriptor;

// A value from the command line as JSON: numbers and booleans as they are,
// anything else as a string (which the parser then rejects with the field).
std::string json_value(const FieldDescriptor& field, const std::string& text) {
  if (field.cpp_type() == FieldDescriptor::CPPTYPE_STRING) return "\"" + text + "\"";
  if (text == "true" || text == "false") return text;
  char* end = nullptr;
  std::strtod(text.c_str(), &end);
  if (!text.empty() && end && *end == '\0') return text;
  return "\"" + text + "\"";
}

std::string type_name(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_BOOL: return "bool";
    case FieldDescriptor::CPPTYPE_FLOAT:
    case FieldDescriptor::CPPTYPE_DOUBLE: return "float";
    default: return "uint";
  }
}

}  // namespace

std::string integrator_name(const v1::Integrator& config) {
  switch (config.kind_case()) {
    case v1::Integrator::kPt: return "pt";
    case v1::Integrator::kPm: return "pm";
    case v1::Integrator::KIND_NOT_SET: break;
  }
  return "";
}

v1::Integrator integrator_from_params(const std::string& integrator,
                                      const std::vector<std::pair<std::string, std::string>>& params) {
  const IntegratorEntry& entry = find_integrator(integrator);
  v1::Integrator config;
  google::protobuf::Message* message = entry.params(config);
  for (const auto& [name, value] : params) {
    const FieldDescriptor* field = message->GetDescriptor()->FindFieldByName(name);
    if (!field) throw InputError("params." + name, "unknown parameter of integrator " + integrator);
    std::unique_ptr<google::protobuf::Message> one(message->New());
    parse_json_strict("{\"" + name + "\": " + json_value(*field, value) + "}", *one, "params");
    message->MergeFrom(*one);
  }
  return config;
}

std::string describe_integrators() {
  std::ostringstream out;
  for (const auto& e : integrators()) {
    v1::Integrator config;
    const auto* d = e.params(config)->GetDescriptor();
    out << "  " << e.name << ": " << e.summary << "\n";
    for (int i = 0; i < d->field_count(); ++i) {
      const FieldDescriptor& f = *d->field(i);
      const v1::Rule& r = f.options().GetExtension(v1::rule);
      out << "      " << f.name() << " (" << type_name(f) << ", default " << r.default_value() << "): " << r.doc()
          << "\n";
    }
  }
  return out.str();
}

std::unique_ptr<Renderer> Renderer::create(std::shared_ptr<const Scene> scene, const v1::Integrator& config,
                                           RendererOptions options) {
  if (config.kind_case() == v1::Integrator::KIND_NOT_SET) throw InputError("integrator", "required");
  const IntegratorEntry& entry = find_integrator(integrator_name(config));
  v1::Integrator filled = config;
  google::protobuf::Message* params = entry.params(filled);
  apply_rule_defaults(*params);
  check_rules(*params, "params");
  std::unique_ptr<Renderer> renderer = entry.create(std::move(scene), filled);
  if (options.store) renderer->use_store(std::move(options.store));
  return renderer;
}

}  // namespace snell
