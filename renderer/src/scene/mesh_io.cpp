#include "scene/mesh_io.h"

#include <assimp/BaseImporter.h>
#include <assimp/IOSystem.hpp>
#include <assimp/Importer.hpp>
#include <assimp/MemoryIOWrapper.h>
#include <assimp/ProgressHandler.hpp>
#include <assimp/importerdesc.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <cmath>
#include <cstring>
#include <exception>

#include "scene/budget.h"
#include "snell/error.h"

namespace snell {
namespace {

// Serves one file, the upload, under one name, and refuses every other path:
// no glTF buffer URI, OBJ mtllib or anything else reaches the disk.
class BlobIOSystem final : public Assimp::IOSystem {
 public:
  BlobIOSystem(const std::string& bytes, std::string name, std::vector<std::string>* refused)
      : bytes_(bytes), name_(std::move(name)), refused_(refused) {}

  bool Exists(const char* path) const override { return name_ == path; }
  char getOsSeparator() const override { return '/'; }
  Assimp::IOStream* Open(const char* path, const char* mode) override {
    if (name_ != path || std::strchr(mode, 'w') || std::strchr(mode, 'a')) return refuse(path);
    return new Assimp::MemoryIOStream(reinterpret_cast<const uint8_t*>(bytes_.data()), bytes_.size());
  }
  void Close(Assimp::IOStream* stream) override { delete stream; }
  // The base class would call mkdir, chdir and remove.
  bool CreateDirectory(const std::string& path) override { return refuse(path.c_str()), false; }
  bool ChangeDirectory(const std::string& path) override { return refuse(path.c_str()), false; }
  bool DeleteFile(const std::string& path) override { return refuse(path.c_str()), false; }

 private:
  Assimp::IOStream* refuse(const char* path) {
    if (refused_) refused_->push_back(path);
    return nullptr;
  }
  const std::string& bytes_;
  std::string name_;
  std::vector<std::string>* refused_;
};

// Assimp reports progress from inside its readers (per line of an OBJ) and
// between post-processing steps, and ignores Update's result; throwing is the
// way to stop it. It catches the exception and returns no scene, so the
// handler keeps it for read_mesh to rethrow.
class BudgetProgress final : public Assimp::ProgressHandler {
 public:
  BudgetProgress(const BuildBudget* budget, std::exception_ptr* aborted, const std::string& field)
      : budget_(budget), aborted_(aborted), field_(field) {}
  bool Update(float) override {
    // A clock read per OBJ line would cost more than the parse: check every 256 calls.
    if (!budget_ || (++calls_ & 255) != 1) return true;
    try {
      budget_->check(field_);
    } catch (const BuildAborted&) {
      *aborted_ = std::current_exception();
      throw;
    }
    return true;
  }

 private:
  const BuildBudget* budget_;
  std::exception_ptr* aborted_;
  const std::string& field_;
  uint64_t calls_ = 0;
};

// The importer's name for each format; every other importer is removed, so
// that no content sniffing can hand the bytes to a parser we did not choose.
const char* importer_name(MeshFormat format) {
  switch (format) {
    case MeshFormat::kObj: return "Wavefront Object Importer";
    case MeshFormat::kPly: return "Stanford Polygon Library (PLY) Importer";
    case MeshFormat::kGlb: return "glTF2 Importer";
  }
  return "";
}

void keep_only_importer(Assimp::Importer& importer, MeshFormat format) {
  for (size_t i = importer.GetImporterCount(); i-- > 0;) {
    if (std::strcmp(importer.GetImporterInfo(i)->mName, importer_name(format)) == 0) continue;
    Assimp::BaseImporter* other = importer.GetImporter(i);
    importer.UnregisterLoader(other);
    delete other;  // unregistered importers are no longer the Importer's to delete
  }
  if (importer.GetImporterCount() != 1)
    throw std::logic_error(std::string("Assimp has no ") + importer_name(format));
}

// Polygon sizes and totals, counted over node instances as the importer will
// flatten them (PreTransformVertices copies a mesh once per node using it).
struct RawCounts {
  uint64_t vertices = 0, triangles = 0, polygons = 0, work = 0;
  uint32_t max_polygon = 0;
};

// The scene is not yet validated (validation walks every face, however large),
// so pointers are checked before they are followed.
void count_raw(const aiScene& scene, const std::string& field, const MeshLimits& limits, RawCounts& c) {
  const auto broken = [&]() { throw InputError(field, "cannot read mesh: the importer's scene is incomplete"); };
  if (scene.mNumMeshes && !scene.mMeshes) broken();
  std::vector<RawCounts> per_mesh(scene.mNumMeshes);
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) {
    if (!scene.mMeshes[m] || (scene.mMeshes[m]->mNumFaces && !scene.mMeshes[m]->mFaces)) broken();
    const aiMesh& mesh = *scene.mMeshes[m];
    RawCounts& r = per_mesh[m];
    r.vertices = mesh.mNumVertices;
    for (unsigned f = 0; f < mesh.mNumFaces; ++f) {
      const uint64_t n = mesh.mFaces[f].mNumIndices;
      if (n > limits.max_polygon_vertices)
        throw InputError(field, "a face has " + std::to_string(n) + " vertices, over the limit of " +
                                    std::to_string(limits.max_polygon_vertices) + " per polygon");
      if (n >= 3) r.triangles += n - 2;
      if (n > 3) ++r.polygons;
      if (n > 4) r.work += n * n;  // ear clipping; triangles and quads are split directly
      c.max_polygon = std::max(c.max_polygon, uint32_t(n));
    }
  }
  // Walk the node tree without recursion (its depth is the file's to choose).
  std::vector<const aiNode*> stack{scene.mRootNode};
  while (!stack.empty()) {
    const aiNode* node = stack.back();
    stack.pop_back();
    if (node->mNumMeshes && !node->mMeshes) broken();
    for (unsigned i = 0; i < node->mNumMeshes; ++i) {
      if (node->mMeshes[i] >= scene.mNumMeshes) broken();
      const RawCounts& r = per_mesh[node->mMeshes[i]];
      c.vertices += r.vertices;
      c.triangles += r.triangles;
      c.polygons += r.polygons;
      c.work += r.work;
    }
    const auto over = [&](uint64_t value, uint64_t limit, const char* what) {
      if (value > limit)
        throw InputError(field, "has more than " + std::to_string(limit) + " " + what + " (with node instances)");
    };
    over(c.vertices, limits.max_vertices, "vertices");
    over(c.triangles, limits.max_triangles, "triangles");
    if (c.work > limits.max_triangulation_work)
      throw InputError(field, "its polygons would take more than " + std::to_string(limits.max_triangulation_work) +
                                  " steps to triangulate (the sum of n^2 over faces of n > 4 vertices); "
                                  "triangulate it before uploading");
    if (node->mNumChildren && !node->mChildren) broken();
    for (unsigned i = 0; i < node->mNumChildren; ++i) {
      if (!node->mChildren[i]) broken();
      stack.push_back(node->mChildren[i]);
    }
  }
}

void append_mesh(const aiMesh& mesh, MeshData& out, bool want_normals, const std::string& field) {
  const uint32_t base = uint32_t(out.positions.size() / 3);
  for (unsigned v = 0; v < mesh.mNumVertices; ++v) {
    const aiVector3D& p = mesh.mVertices[v];
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      throw InputError(field, "vertex " + std::to_string(base + v) + " is not finite");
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

[[noreturn]] void import_failed(const Assimp::Importer& importer, const std::exception_ptr& aborted,
                                const std::string& field) {
  if (aborted) std::rethrow_exception(aborted);
  throw InputError(field, std::string("cannot read mesh: ") + importer.GetErrorString());
}

// The imported scene's triangles, in world space, as one mesh.
MeshData collect_triangles(const aiScene& scene, const std::string& field, bool* normals) {
  MeshData out;
  // Normals only when every part of the file has them, so they line up with positions.
  *normals = scene.mNumMeshes > 0;
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) *normals &= scene.mMeshes[m]->HasNormals();
  for (unsigned m = 0; m < scene.mNumMeshes; ++m) append_mesh(*scene.mMeshes[m], out, *normals, field);
  if (out.indices.empty()) throw InputError(field, "mesh has no triangles");
  return out;
}

}  // namespace

MeshData import_mesh(const std::string& bytes, MeshFormat format, const std::string& field, const MeshLimits& limits,
                     const BuildBudget* budget, MeshInfo* info, std::vector<std::string>* refused) {
  const std::string name = std::string("upload.") + format_name(format);
  Assimp::Importer importer;
  keep_only_importer(importer, format);
  importer.SetIOHandler(new BlobIOSystem(bytes, name, refused));  // the importer owns it
  std::exception_ptr aborted;
  importer.SetProgressHandler(new BudgetProgress(budget, &aborted, field));
  // Only triangles are wanted; flatten the node hierarchy into world space.
  importer.SetPropertyInteger(AI_CONFIG_PP_SBP_REMOVE, aiPrimitiveType_POINT | aiPrimitiveType_LINE);

  // Read without post-processing first, so that the sizes the triangulation
  // and the flattening would cost are checked before they run (and before
  // Assimp's validation, which refuses faces over 32767 vertices but walks them all).
  const aiScene* raw = importer.ReadFile(name, 0);
  if (!raw || !raw->mRootNode || (raw->mFlags & AI_SCENE_FLAGS_INCOMPLETE)) import_failed(importer, aborted, field);
  RawCounts counts;
  count_raw(*raw, field, limits, counts);
  if (budget) budget->check(field);
  const aiScene* scene =
      importer.ApplyPostProcessing(aiProcess_ValidateDataStructure | aiProcess_PreTransformVertices |
                                   aiProcess_Triangulate | aiProcess_SortByPType | aiProcess_JoinIdenticalVertices);
  if (!scene || aborted) import_failed(importer, aborted, field);

  bool normals = false;
  MeshData out = collect_triangles(*scene, field, &normals);
  if (info) *info = {format_name(format), bytes.size(), out.positions.size() / 3, out.indices.size() / 3,
                     counts.polygons, counts.max_polygon, normals};
  return out;
}

MeshData read_mesh(const std::string& bytes, const std::string& name, const std::string& field,
                   const MeshLimits& limits, const BuildBudget* budget, MeshInfo* info) {
  if (bytes.empty()) throw InputError(field, "mesh '" + name + "' is empty");
  if (bytes.size() > limits.max_bytes)
    throw InputError(field, "mesh '" + name + "' has " + std::to_string(bytes.size()) + " bytes, over the limit of " +
                                std::to_string(limits.max_bytes));
  const MeshFormat format = mesh_format(bytes, name, field);
  check_mesh_structure(bytes, format, field, limits);
  return import_mesh(bytes, format, field, limits, budget, info);
}

MeshInfo inspect_mesh(const std::string& bytes, const std::string& name, const std::string& field,
                      const MeshLimits& limits) {
  MeshInfo info;
  read_mesh(bytes, name, field, limits, nullptr, &info);
  return info;
}

}  // namespace snell
