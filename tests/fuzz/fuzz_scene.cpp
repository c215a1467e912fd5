// Scene JSON, as the coordinator and the worker receive it: parse strictly,
// apply defaults and check every rule. Bad input must be an InputError;
// anything else (a crash, a sanitizer report, another exception) is a finding.
#include <cstdint>
#include <string_view>

#include "snell/scene.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    snell::v1::Scene scene = snell::parse_scene_json(std::string_view(reinterpret_cast<const char*>(data), size));
    snell::apply_defaults_and_validate(scene);
  } catch (const snell::InputError&) {
  }
  return 0;
}
