#include "scene/mesh_io.h"

#include <assimp/Importer.hpp>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <filesystem>

#include "snell/error.h"

namespace snell {
namespace {

void append_mesh(const aiMesh& mesh, MeshData& out, bool want_normals) {
  const uint32_t base = uint32_t(out.positions.size() / 3);
  for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
    const aiVector3D& p = mesh.mVertices[v];
    out.positions.insert(out.positions.end(), {p.x, p.y, p.z});
    if (want_normals) {
      const aiVector3D& n = mesh.mNormals[v];
      out.normals.insert(out.normals.end(), {n.x, n.y, n.z});
    }
  }
  for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
    const aiFace& face = mesh.mFaces[f];
    if (face.mNumIndices != 3) continue;  // points and lines left over after triangulation
    out.indices.insert(out.indices.end(), {base + face.mIndices[0], base + face.mIndices[1], base + face.mIndices[2]});
  }
}

}  // namespace

MeshData read_mesh(const std::string& bytes, const std::string& name, const std::string& field) {
  if (bytes.empty()) throw InputError(field, "mesh '" + name + "' is empty");
  std::string hint = std::filesystem::path(name).extension().string();
  if (!hint.empty() && hint[0] == '.') hint.erase(0, 1);
  Assimp::Importer importer;
  // Only triangles are wanted; flatten the node hierarchy into world space.
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);
  const unsigned flags = aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_PreTransformVertices |
                         aiProcess_SortByPType;
  const aiScene* scene = importer.ReadFileFromMemory(bytes.data(), bytes.size(), flags, hint.c_str());
  if (!scene || !scene->mRootNode || (scene->mFlags & AI_SCENE_FLAGS_INCOMPLETE))
    throw InputError(field, "cannot read mesh '" + name + "': " + importer.GetErrorString());
  MeshData out;
  // Normals only when every part of the file has them, so they line up with positions.
  bool all_have_normals = scene->mNumMeshes > 0;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) all_have_normals &= scene->mMeshes[m]->HasNormals();
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) append_mesh(*scene->mMeshes[m], out, all_have_normals);
  if (out.indices.empty()) throw InputError(field, "mesh '" + name + "' has no triangles");
  return out;
}

}  // namespace snell
