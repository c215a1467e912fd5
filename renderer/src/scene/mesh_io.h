// Mesh files (OBJ, PLY and the other formats Assimp reads), from bytes in memory
// so the CLI's files and the service's uploaded blobs take the same path.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace snell {

struct MeshData {
  std::vector<float> positions;  // x y z per vertex
  std::vector<uint32_t> indices; // 3 per triangle
  std::vector<float> normals;    // per vertex, or empty when the file has none
};

// `name` gives the format by its extension; errors name `field`.
MeshData read_mesh(const std::string& bytes, const std::string& name, const std::string& field);

}  // namespace snell
