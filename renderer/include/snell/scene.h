// Loading a scene: parse the JSON (the protobuf JSON mapping of snell.v1.Scene),
// apply defaults and checks, read meshes, and build only what the scene uses.
#pragma once

#include <functional>
#include <memory>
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

// Build the renderable scene from a validated description: read meshes, build
// the Embree BVH and the light structures the scene needs, and nothing else.
std::shared_ptr<const Scene> build_scene(std::shared_ptr<Device> device, const v1::Scene& scene,
                                         const MeshReader& meshes);

const v1::BuildReport& build_report(const Scene& scene);
int image_width(const Scene& scene);
int image_height(const Scene& scene);

}  // namespace snell
