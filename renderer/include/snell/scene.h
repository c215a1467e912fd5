// Loading a scene: parse the JSON (the protobuf JSON mapping of snell.v1.Scene),
// apply defaults and checks, read meshes, and build only what the scene uses.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <string_view>

#include "scene.pb.h"
#include "snell/error.h"

namespace snell {

class Device;  // wraps an Embree device; one per process serves every scene
class Scene;   // a built, renderable scene; immutable and shared across threads

// Where mesh content comes from, given a mesh's `file` and `blob` fields and the
// field path for errors. The CLI reads files relative to the scene file; the
// worker fetches blobs from the coordinator and refuses files.
using MeshReader = std::function<std::string(const v1::Mesh& mesh, const std::string& field)>;
MeshReader files_relative_to(std::string base_dir);

// Parse scene JSON strictly: unknown fields and wrong types are errors that
// name the field path. No defaults are applied.
v1::Scene parse_scene_json(std::string_view json);
// Fill every absent field that has a default (from the (rule) options in
// scene.proto) and check every rule and cross-field constraint.
void apply_defaults_and_validate(v1::Scene& scene);
// Both, from a file; also returns the file's directory for relative meshes.
v1::Scene load_scene_file(const std::string& path, std::string* base_dir = nullptr);

std::shared_ptr<Device> make_device();

// What one mesh file may hold. Every import checks these, and inspect_mesh
// checks them when a mesh is submitted, before any worker sees it. Each bounds
// the work or memory a single upload can cost a worker.
struct MeshLimits {
  uint64_t max_bytes = uint64_t(1) << 28;  // 256 MiB of file
  // Vertices as the importer holds them, before identical ones are welded (an
  // OBJ has one per face corner) and after node instances are flattened.
  uint64_t max_vertices = uint64_t(1) << 25;
  uint64_t max_triangles = uint64_t(1) << 24;  // after triangulation
  // Polygons are triangulated by ear clipping, which takes time n^2 in a
  // face's n vertices: one face may have at most this many vertices ...
  uint32_t max_polygon_vertices = 1024;
  // ... and the sum of n^2 over the faces of more than 4 vertices is bounded
  // too (about 0.7 s of triangulation on a 2024 server core).
  uint64_t max_triangulation_work = uint64_t(1) << 27;
  // glTF node hierarchies are walked recursively by the importer.
  uint32_t max_node_depth = 256;
};

// What inspect_mesh found in a mesh file that imports within the limits.
struct MeshInfo {
  std::string format;                 // "obj", "ply" or "glb"
  uint64_t bytes = 0;                 // of the file
  uint64_t vertices = 0;              // after welding identical vertices: what a worker stores
  uint64_t triangles = 0;             // after triangulation
  uint64_t polygons = 0;              // faces of more than 3 vertices that were triangulated
  uint32_t max_polygon_vertices = 0;  // of the largest face
  bool normals = false;               // the file has a shading normal for every vertex
};

// Import a mesh file the way a worker will, without touching any file: the
// bytes are all there is. `name` (the uploaded file's name) gives the format
// by its extension (.obj, .ply, .glb; by content when it has none). Throws
// InputError naming `field` for a format not accepted, a reference to another
// file, an empty or unreadable file, a file over a limit, or one with no triangles.
MeshInfo inspect_mesh(const std::string& bytes, const std::string& name, const std::string& field,
                      const MeshLimits& limits = {});

// How far a build may go. The worker sets these per task so that one scene
// cannot hold a worker for longer, or in more memory, than it allows, and so
// that a cancelled job stops building. Zero means no limit.
struct BuildOptions {
  const std::atomic<bool>* cancel = nullptr;  // the build stops soon after this becomes true
  uint64_t max_bytes = 0;                     // scene arrays, imported meshes and the estimated BVH
  double max_seconds = 0;                     // wall-clock time from the start of build_scene
  MeshLimits mesh_limits;                     // for each mesh file
};

// A build stopped for the worker's reasons, not the input's: cancelled, or over
// its time or memory budget. Deliberately not an InputError, because the same
// scene may build later, or on a worker with a larger budget.
class BuildAborted : public std::runtime_error {
 public:
  enum class Reason { kCancelled, kOverTime, kOverMemory };
  BuildAborted(Reason reason, std::string field, const std::string& message)
      : std::runtime_error(field.empty() ? message : field + ": " + message),
        reason_(reason),
        field_(std::move(field)) {}
  Reason reason() const { return reason_; }
  // The part of the scene being built when it stopped (e.g. "shapes[3].mesh").
  const std::string& field() const { return field_; }

 private:
  Reason reason_;
  std::string field_;
};

// Build the renderable scene from a validated description: read meshes, build
// the Embree BVH and the light structures the scene needs, and nothing else.
// Throws InputError for bad input and BuildAborted when `options` stop it.
std::shared_ptr<const Scene> build_scene(std::shared_ptr<Device> device, const v1::Scene& scene,
                                         const MeshReader& meshes, const BuildOptions& options = {});

const v1::BuildReport& build_report(const Scene& scene);
int image_width(const Scene& scene);
int image_height(const Scene& scene);

}  // namespace snell
