// Scene parsing, defaults and cross-field checks.

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>

#include <google/protobuf/util/json_util.h>

#include "schema/json.h"
#include "schema/rules.h"
#include "snell/scene.h"

namespace snell {
namespace {

using Floats = google::protobuf::RepeatedField<float>;

std::string read_text_file(const std::string& path, const std::string& field) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(field, "cannot read '" + path + "'");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}


float length3(const Floats& v) { return std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

// Absent parts that have a default made of other messages.
void create_defaulted_messages(v1::Scene& scene) {
  scene.mutable_camera();
  for (auto& shape : *scene.mutable_shapes())
    if (shape.material().kind_case() == v1::Material::KIND_NOT_SET) shape.mutable_material()->mutable_diffuse();
}

bool has_any_light(const v1::Scene& scene) {
  if (scene.lights_size() > 0) return true;
  for (const auto& shape : scene.shapes())
    if (shape.has_emission()) return true;
  return false;
}

void check_mesh(const v1::Mesh& mesh, const std::string& path) {
  const bool inline_data = mesh.positions_size() > 0 || mesh.indices_size() > 0;
  const int sources = int(inline_data) + int(!mesh.file().empty() || !mesh.blob().empty());
  if (sources == 0) throw InputError(path, "needs positions and indices, or a file");
  if (sources > 1) throw InputError(path, "give either positions and indices or a file, not both");
  if (!inline_data) {
    if (!mesh.blob().empty() && !std::regex_match(mesh.blob(), std::regex("[0-9a-f]{64}")))
      throw InputError(path + ".blob", "must be a sha256 in lowercase hex");
    return;
  }
  if (mesh.positions_size() == 0) throw InputError(path + ".positions", "required with indices");
  if (mesh.indices_size() == 0) throw InputError(path + ".indices", "required with positions");
  const uint32_t vertices = mesh.positions_size() / 3;
  for (int i = 0; i < mesh.indices_size(); ++i)
    if (mesh.indices(i) >= vertices)
      throw InputError(path + ".indices[" + std::to_string(i) + "]",
                       "vertex " + std::to_string(mesh.indices(i)) + " does not exist (mesh has " +
                           std::to_string(vertices) + ")");
  if (mesh.normals_size() && mesh.normals_size() != mesh.positions_size())
    throw InputError(path + ".normals", "must have one normal per vertex (" + std::to_string(mesh.positions_size()) +
                                            " values), has " + std::to_string(mesh.normals_size()));
}

void check_shape(const v1::Shape& shape, const std::string& path) {
  switch (shape.geometry_case()) {
    case v1::Shape::GEOMETRY_NOT_SET: throw InputError(path, "needs one of mesh, quad, sphere");
    case v1::Shape::kMesh: check_mesh(shape.mesh(), path + ".mesh"); break;
    case v1::Shape::kQuad:
    case v1::Shape::kSphere: break;
  }
  if (shape.has_transform()) {
    const auto& t = shape.transform();
    if (length3(t.rotate_axis()) == 0) throw InputError(path + ".transform.rotate_axis", "must not be zero");
    for (int i = 0; i < 3; ++i)
      if (t.scale(i) == 0) throw InputError(path + ".transform.scale", "must not be zero");
    if (shape.has_sphere() && (t.scale(0) != t.scale(1) || t.scale(0) != t.scale(2)))
      throw InputError(path + ".transform.scale", "a sphere takes only a uniform scale");
  }
}

void check_camera(const v1::Camera& camera) {
  if (uint64_t(camera.width()) * camera.height() > (uint64_t(1) << 26))
    throw InputError("camera", "width x height must be at most 67108864 pixels");
  if (camera.position_size() && camera.look_at_size()) {
    const float d[3] = {camera.look_at(0) - camera.position(0), camera.look_at(1) - camera.position(1),
                        camera.look_at(2) - camera.position(2)};
    if (d[0] == 0 && d[1] == 0 && d[2] == 0) throw InputError("camera.look_at", "must differ from camera.position");
    const float c[3] = {d[1] * camera.up(2) - d[2] * camera.up(1), d[2] * camera.up(0) - d[0] * camera.up(2),
                        d[0] * camera.up(1) - d[1] * camera.up(0)};
    if (c[0] == 0 && c[1] == 0 && c[2] == 0) throw InputError("camera.up", "must not be parallel to the view direction");
  }
  if (length3(camera.up()) == 0) throw InputError("camera.up", "must not be zero");
}

}  // namespace

v1::Scene parse_scene_json(std::string_view json) {
  v1::Scene scene;
  parse_json_strict(json, scene);
  return scene;
}

void apply_defaults_and_validate(v1::Scene& scene) {
  create_defaulted_messages(scene);
  // With no light at all the scene is lit by a white sky rather than black.
  if (!has_any_light(scene)) scene.add_lights()->mutable_environment();
  apply_rule_defaults(scene);
  check_rules(scene);
  check_camera(scene.camera());
  for (int i = 0; i < scene.shapes_size(); ++i) check_shape(scene.shapes(i), "shapes[" + std::to_string(i) + "]");
  for (int i = 0; i < scene.lights_size(); ++i)
    if (scene.lights(i).kind_case() == v1::Light::KIND_NOT_SET)
      throw InputError("lights[" + std::to_string(i) + "]", "needs one of point, environment");
}

v1::Scene load_scene_file(const std::string& path, std::string* base_dir) {
  v1::Scene scene = parse_scene_json(read_text_file(path, "scene"));
  apply_defaults_and_validate(scene);
  if (base_dir) *base_dir = std::filesystem::path(path).parent_path().string();
  return scene;
}

MeshReader files_relative_to(std::string base_dir) {
  return [base = std::move(base_dir)](const v1::Mesh& mesh, const std::string& field) {
    if (!mesh.blob().empty()) throw InputError(field + ".blob", "mesh blobs are read only by the service");
    std::filesystem::path p(mesh.file());
    if (p.is_relative() && !base.empty()) p = std::filesystem::path(base) / p;
    return read_text_file(p.string(), field + ".file");
  };
}

}  // namespace snell
