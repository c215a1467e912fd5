// Mesh files (OBJ, PLY, binary glTF), from bytes in memory so the CLI's files
// and the service's uploaded blobs take the same path. Assimp reads them
// through an IOSystem that serves those bytes and nothing else: a worker
// renders only what it was sent, whatever paths the file names.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "scene/mesh_formats.h"
#include "snell/scene.h"

namespace snell {

class BuildBudget;

struct MeshData {
  std::vector<float> positions;  // x y z per vertex
  std::vector<uint32_t> indices; // 3 per triangle
  std::vector<float> normals;    // per vertex, or empty when the file has none
};

// `name` gives the format (mesh_format); errors name `field`. Checks the
// limits, and `budget` (when given) between the importer's steps and inside
// its reading. Fills `info` when given.
MeshData read_mesh(const std::string& bytes, const std::string& name, const std::string& field,
                   const MeshLimits& limits, const BuildBudget* budget = nullptr, MeshInfo* info = nullptr);

// The Assimp step of read_mesh alone, without check_mesh_structure: for tests
// that show the IOSystem by itself keeps the importer from every other file.
// `refused` (when given) receives each path the importer asked for and was refused.
MeshData import_mesh(const std::string& bytes, MeshFormat format, const std::string& field, const MeshLimits& limits,
                     const BuildBudget* budget = nullptr, MeshInfo* info = nullptr,
                     std::vector<std::string>* refused = nullptr);

}  // namespace snell
