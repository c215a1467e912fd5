// build_scene: from a validated description to the renderable Scene, building
// only what the scene uses.
#include <algorithm>
#include <chrono>
#include <set>

#include "materials/registry.h"
#include "scene/budget.h"
#include "scene/mesh_io.h"
#include "scene/scene.h"

namespace snell {
namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

Vec3 vec3(const google::protobuf::RepeatedField<float>& v) { return {v[0], v[1], v[2]}; }

// An affine transform: scale, then rotate, then translate.
struct Affine {
  Vec3 row[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};  // rotation * scale
  Vec3 inv_scale{1, 1, 1};
  Vec3 rot[3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  Vec3 translate;
  float uniform_scale = 1;

  Vec3 vector(Vec3 v) const { return {dot(row[0], v), dot(row[1], v), dot(row[2], v)}; }
  Vec3 point(Vec3 p) const { return vector(p) + translate; }
  // Normals transform by the inverse transpose: R * S^-1.
  Vec3 normal(Vec3 n) const {
    const Vec3 s = n * inv_scale;
    return normalize(Vec3{dot(rot[0], s), dot(rot[1], s), dot(rot[2], s)});
  }
};

Affine make_affine(const v1::Shape& shape) {
  Affine a;
  if (!shape.has_transform()) return a;
  const auto& t = shape.transform();
  const Vec3 axis = normalize(vec3(t.rotate_axis()));
  const float angle = t.rotate_deg() * kPi / 180.0f;
  const float c = std::cos(angle), s = std::sin(angle), k = 1 - c;
  // Rodrigues' rotation matrix.
  a.rot[0] = {c + axis.x * axis.x * k, axis.x * axis.y * k - axis.z * s, axis.x * axis.z * k + axis.y * s};
  a.rot[1] = {axis.y * axis.x * k + axis.z * s, c + axis.y * axis.y * k, axis.y * axis.z * k - axis.x * s};
  a.rot[2] = {axis.z * axis.x * k - axis.y * s, axis.z * axis.y * k + axis.x * s, c + axis.z * axis.z * k};
  const Vec3 scale = vec3(t.scale());
  for (int i = 0; i < 3; ++i) a.row[i] = a.rot[i] * scale;
  a.inv_scale = {1 / scale.x, 1 / scale.y, 1 / scale.z};
  a.translate = vec3(t.translate());
  a.uniform_scale = std::fabs(scale.x);
  return a;
}

// What Embree's BVH takes per primitive, an upper bound on BuildReport.bvh_bytes
// divided by the primitive count (test_build_limits measures it), so the
// memory budget is checked before the BVH is built.
constexpr uint64_t kBvhBytesPerPrimitive = 256;

// How many triangles of a mesh are copied between checks of the budget.
constexpr size_t kTrianglesPerCheck = size_t(1) << 16;

template <typename T>
uint64_t bytes_of(const std::vector<T>& v) {
  return uint64_t(v.capacity()) * sizeof(T);
}

struct Bounds {
  Vec3 lo{kInf, kInf, kInf}, hi{-kInf, -kInf, -kInf};
  void add(Vec3 p) {
    lo = min(lo, p);
    hi = max(hi, p);
  }
  bool empty() const { return lo.x > hi.x; }
};

}  // namespace

class SceneBuilder {
 public:
  SceneBuilder(std::shared_ptr<Device> device, const v1::Scene& desc, const MeshReader& meshes,
               const BuildOptions& options)
      : desc_(desc), meshes_(meshes), budget_(options), scene_(std::make_shared<Scene>()) {
    scene_->device_ = std::move(device);
  }

  std::shared_ptr<const Scene> build() {
    const auto t0 = Clock::now();
    for (int i = 0; i < desc_.shapes_size(); ++i) {
      const std::string path = "shapes[" + std::to_string(i) + "]";
      budget_.check(path);
      add_shape(desc_.shapes(i), path);
      budget_.check_bytes(held_bytes(), path);
    }
    pad_for_embree();
    set_bounds_and_camera();
    report_.set_load_seconds(seconds_since(t0));
    const auto t1 = Clock::now();
    budget_.check("shapes");
    budget_.check_bytes(held_bytes() + bvh_estimate(), "shapes");
    build_bvh();
    build_lights();
    report_.set_build_seconds(seconds_since(t1));
    finish_report();
    return scene_;
  }

 private:
  void add_shape(const v1::Shape& shape, const std::string& path) {
    ShapeData data;
    const Affine xf = make_affine(shape);
    switch (shape.geometry_case()) {
      case v1::Shape::kMesh: add_mesh(shape.mesh(), xf, path + ".mesh", data); break;
      case v1::Shape::kQuad: add_quad(shape.quad(), xf, data); break;
      case v1::Shape::kSphere: add_sphere(shape.sphere(), xf, data); break;
      case v1::Shape::GEOMETRY_NOT_SET: break;
    }
    if (data.prim_count == 0) return;  // nothing left after dropping degenerate primitives
    const uint32_t index = uint32_t(scene_->shapes_.size());
    const int t = int(data.type);
    scene_->shape_starts_[t].push_back(data.first_prim);
    scene_->shape_ids_[t].push_back(index);
    data.material = uint32_t(scene_->materials_.size());
    scene_->materials_.push_back(make_material(shape.material()));
    material_kinds_.insert(std::string(scene_->materials_.back()->kind()));
    if (shape.has_emission()) {
      data.emission = {shape.emission().radiance(0), shape.emission().radiance(1), shape.emission().radiance(2)};
      data.two_sided_emission = shape.emission().two_sided();
    }
    scene_->shapes_.push_back(data);
  }

  MeshData mesh_data(const v1::Mesh& mesh, const std::string& path) {
    if (mesh.positions_size() > 0) {
      MeshData m;
      m.positions.assign(mesh.positions().begin(), mesh.positions().end());
      m.indices.assign(mesh.indices().begin(), mesh.indices().end());
      m.normals.assign(mesh.normals().begin(), mesh.normals().end());
      return m;
    }
    // An uploaded mesh keeps the `file` its author wrote; errors name that field.
    const std::string field = path + (mesh.file().empty() ? ".blob" : ".file");
    return read_mesh(meshes_(mesh, path), mesh.file().empty() ? mesh.blob() : mesh.file(), field,
                     budget_.mesh_limits(), &budget_);
  }

  void add_mesh(const v1::Mesh& mesh, const Affine& xf, const std::string& path, ShapeData& data) {
    MeshData m = mesh_data(mesh, path);
    // The imported copy and the scene's arrays are held together while it is copied in.
    budget_.check_bytes(held_bytes() + bytes_of(m.positions) + bytes_of(m.indices) + bytes_of(m.normals), path);
    const bool normals = mesh.shading_normals() && !m.normals.empty();
    auto& s = *scene_;
    data.type = GeometryType::Triangles;
    data.first_prim = uint32_t(s.indices_.size() / 3);
    data.first_vertex = uint32_t(s.vertices_.size() / 3);
    const size_t nv = m.positions.size() / 3;
    for (size_t v = 0; v < nv; ++v) {
      const Vec3 p = xf.point({m.positions[3 * v], m.positions[3 * v + 1], m.positions[3 * v + 2]});
      s.vertices_.insert(s.vertices_.end(), {p.x, p.y, p.z});
      bounds_.add(p);
    }
    if (normals) {
      data.normal_base = int32_t(s.normals_.size() / 3);
      for (size_t v = 0; v < nv; ++v) {
        Vec3 n = xf.normal({m.normals[3 * v], m.normals[3 * v + 1], m.normals[3 * v + 2]});
        if (!is_finite(n)) n = {0, 0, 0};  // a zero normal falls back to the geometric one
        s.normals_.insert(s.normals_.end(), {n.x, n.y, n.z});
      }
      report_.set_shading_normal_vertices(report_.shading_normal_vertices() + nv);
    }
    for (size_t t = 0; t + 2 < m.indices.size(); t += 3) {
      if (t % (3 * kTrianglesPerCheck) == 0) budget_.check(path);
      const uint32_t i0 = m.indices[t], i1 = m.indices[t + 1], i2 = m.indices[t + 2];
      if (i0 >= nv || i1 >= nv || i2 >= nv)
        throw InputError(path, "triangle " + std::to_string(t / 3) + " refers to a vertex that does not exist");
      if (is_degenerate(data.first_vertex + i0, data.first_vertex + i1, data.first_vertex + i2)) {
        ++degenerate_;
        continue;
      }
      s.indices_.insert(s.indices_.end(), {data.first_vertex + i0, data.first_vertex + i1, data.first_vertex + i2});
    }
    data.prim_count = uint32_t(s.indices_.size() / 3) - data.first_prim;
    report_.set_vertices(report_.vertices() + nv);
  }

  // Zero-area triangles can never be hit robustly and have no normal; drop them.
  bool is_degenerate(uint32_t a, uint32_t b, uint32_t c) const {
    const auto& v = scene_->vertices_;
    const Vec3 p0{v[3 * a], v[3 * a + 1], v[3 * a + 2]}, p1{v[3 * b], v[3 * b + 1], v[3 * b + 2]},
        p2{v[3 * c], v[3 * c + 1], v[3 * c + 2]};
    const Vec3 n = cross(p1 - p0, p2 - p0);
    return !(length_sq(n) > 0) || !is_finite(n);
  }

  void add_quad(const v1::Quad& quad, const Affine& xf, ShapeData& data) {
    auto& s = *scene_;
    const Vec3 c = xf.point(vec3(quad.corner())), u = xf.vector(vec3(quad.edge_u())), v = xf.vector(vec3(quad.edge_v()));
    const Vec3 n = cross(u, v);
    data.type = GeometryType::Quads;
    data.first_prim = uint32_t(s.quads_.size());
    if (!(length_sq(n) > 0) || !is_finite(n)) {
      ++degenerate_;
      return;
    }
    s.quads_.push_back({c, u, v, normalize(n)});
    const uint32_t base = uint32_t(s.quad_vertices_.size() / 3);
    for (Vec3 p : {c, c + u, c + u + v, c + v}) {
      s.quad_vertices_.insert(s.quad_vertices_.end(), {p.x, p.y, p.z});
      bounds_.add(p);
    }
    s.quad_indices_.insert(s.quad_indices_.end(), {base, base + 1, base + 2, base + 3});
    data.prim_count = 1;
  }

  void add_sphere(const v1::Sphere& sphere, const Affine& xf, ShapeData& data) {
    auto& s = *scene_;
    const Vec3 c = xf.point(vec3(sphere.center()));
    const float r = sphere.radius() * xf.uniform_scale;
    data.type = GeometryType::Spheres;
    data.first_prim = uint32_t(s.sphere_data_.size());
    s.sphere_data_.push_back({c, r});
    s.spheres_.insert(s.spheres_.end(), {c.x, c.y, c.z, r});
    bounds_.add(c - Vec3{r, r, r});
    bounds_.add(c + Vec3{r, r, r});
    data.prim_count = 1;
  }

  // The scene's arrays as they are now.
  uint64_t held_bytes() const {
    const auto& s = *scene_;
    return bytes_of(s.vertices_) + bytes_of(s.indices_) + bytes_of(s.normals_) + bytes_of(s.quads_) +
           bytes_of(s.quad_vertices_) + bytes_of(s.quad_indices_) + bytes_of(s.sphere_data_) + bytes_of(s.spheres_) +
           bytes_of(s.shapes_);
  }

  uint64_t bvh_estimate() const {
    const auto& s = *scene_;
    return kBvhBytesPerPrimitive * (s.indices_.size() / 3 + s.quads_.size() + s.sphere_data_.size());
  }

  // Embree reads vertex buffers with 16-byte loads: keep the last one readable.
  void pad_for_embree() {
    scene_->vertices_.push_back(0);
    scene_->quad_vertices_.push_back(0);
  }

  void set_bounds_and_camera() {
    auto& s = *scene_;
    if (bounds_.empty()) bounds_.add({0, 0, 0});
    s.center_ = (bounds_.lo + bounds_.hi) * 0.5f;
    s.radius_ = 0.5f * length(bounds_.hi - bounds_.lo);
    // Nothing left but a point (every primitive degenerate): frame a unit sphere around it.
    if (!(s.radius_ > 0)) s.radius_ = 1;
    const auto& cam = desc_.camera();
    const float fov = cam.fov_deg();
    const Vec3 look_at = cam.look_at_size() ? vec3(cam.look_at()) : s.center_;
    Vec3 position;
    if (cam.position_size()) {
      position = vec3(cam.position());
    } else {
      // Fit the bounding sphere in the narrower field of view, seen from +z.
      const float aspect = float(cam.width()) / float(cam.height());
      const float half = 0.5f * fov * kPi / 180.0f;
      const float narrow = std::min(half, std::atan(std::tan(half) * aspect));
      position = look_at + Vec3{0, 0, 1.05f * s.radius_ / std::sin(narrow)};
    }
    s.camera_ = Camera(position, look_at, vec3(cam.up()), fov, int(cam.width()), int(cam.height()));
    for (int i = 0; i < 3; ++i) {
      report_.add_bounds_min(bounds_.lo[i]);
      report_.add_bounds_max(bounds_.hi[i]);
    }
  }

  void build_bvh() {
    auto& s = *scene_;
    GeometryArrays a;
    a.triangle_vertices = {s.vertices_.data(), s.vertices_.size() - 1};
    a.triangle_indices = s.indices_;
    a.quad_vertices = {s.quad_vertices_.data(), s.quad_vertices_.size() - 1};
    a.quad_indices = s.quad_indices_;
    a.spheres = s.spheres_;
    s.bvh_ = std::make_unique<Bvh>(*s.device_, a);
    report_.set_bvh_bytes(uint64_t(std::max<int64_t>(0, s.bvh_->bytes())));
    if (!s.indices_.empty()) report_.add_embree_geometries("triangles");
    if (!s.quad_indices_.empty()) report_.add_embree_geometries("quads");
    if (!s.spheres_.empty()) report_.add_embree_geometries("spheres");
  }

  void build_lights() {
    auto& s = *scene_;
    std::vector<AreaLight> area;
    for (uint32_t i = 0; i < s.shapes_.size(); ++i)
      if (!s.shapes_[i].emission.is_black())
        area.push_back({i, s.shapes_[i].emission, s.shapes_[i].two_sided_emission, 0, {}});
    std::vector<PointLight> points;
    std::optional<Rgb> environment;
    for (const auto& light : desc_.lights()) {
      if (light.has_point())
        points.push_back({vec3(light.point().position()),
                          {light.point().intensity(0), light.point().intensity(1), light.point().intensity(2)}});
      if (light.has_environment()) {
        const auto& r = light.environment().radiance();
        // Several environments add up to one.
        environment = environment.value_or(Rgb{}) + Rgb{r[0], r[1], r[2]};
      }
    }
    s.lights_.build(s, std::move(area), std::move(points), environment);
  }

  void finish_report() {
    auto& s = *scene_;
    report_.set_shapes(s.shapes_.size());
    report_.set_triangles(s.indices_.size() / 3);
    report_.set_quads(s.quads_.size());
    report_.set_spheres(s.sphere_data_.size());
    report_.set_degenerate_primitives(degenerate_);
    report_.set_area_lights(s.lights_.area_lights().size());
    uint64_t points = 0;
    for (const auto& light : desc_.lights()) points += light.has_point();
    report_.set_point_lights(points);
    report_.set_environment(s.lights_.environment() != nullptr);
    for (const auto& kind : material_kinds_) report_.add_materials(kind);
    report_.set_light_distribution(s.lights_.has_selection_table());
    report_.set_scene_bytes(held_bytes() + s.lights_.bytes());
    s.report_ = report_;
  }

  const v1::Scene& desc_;
  const MeshReader& meshes_;
  BuildBudget budget_;
  std::shared_ptr<Scene> scene_;
  Bounds bounds_;
  std::set<std::string> material_kinds_;
  uint64_t degenerate_ = 0;
  v1::BuildReport report_;
};

std::shared_ptr<const Scene> build_scene(std::shared_ptr<Device> device, const v1::Scene& scene,
                                         const MeshReader& meshes, const BuildOptions& options) {
  return SceneBuilder(std::move(device), scene, meshes, options).build();
}

const v1::BuildReport& build_report(const Scene& scene) { return scene.report(); }
int image_width(const Scene& scene) { return scene.camera().width(); }
int image_height(const Scene& scene) { return scene.camera().height(); }

}  // namespace snell
