// A mesh upload in one format (SNELL_FUZZ_FORMAT), as a worker imports it:
// the structural checks, then Assimp behind the IOSystem that serves only the
// upload. Bad input must be an InputError; anything else is a finding.
#include <cstdint>
#include <string>

#include "scene/mesh_io.h"

namespace {

// The default limits, with less triangulation work per input, so that the
// fuzzer spends its time on parsing rather than on ear clipping.
snell::MeshLimits limits() {
  snell::MeshLimits l;
  l.max_triangulation_work = uint64_t(1) << 20;
  return l;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const snell::MeshLimits kLimits = limits();
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    snell::read_mesh(bytes, "upload." SNELL_FUZZ_FORMAT, "mesh", kLimits);
  } catch (const snell::InputError&) {
  }
  return 0;
}
