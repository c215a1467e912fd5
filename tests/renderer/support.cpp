#include "support.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <stdlib.h>

#include <gtest/gtest.h>

namespace snell::test {

std::string source_path(const std::string& relative) { return std::string(SNELL_SOURCE_DIR) + "/" + relative; }

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string& scratch_dir() {
  // Removed with everything in it when the process exits.
  struct Scratch {
    std::string path;
    Scratch() {
      std::string pattern = ::testing::TempDir() + "snell-test-XXXXXX";
      if (!mkdtemp(pattern.data())) throw std::runtime_error("mkdtemp failed for " + pattern);
      path = pattern + "/";
    }
    ~Scratch() {
      std::error_code ignored;
      std::filesystem::remove_all(path, ignored);
    }
  };
  static const Scratch scratch;
  return scratch.path;
}

v1::Scene scene_from_json(const std::string& json) {
  v1::Scene scene = parse_scene_json(json);
  apply_defaults_and_validate(scene);
  return scene;
}

v1::Scene example_scene(const std::string& name, int width, int height) {
  v1::Scene scene = parse_scene_json(read_file(source_path("renderer/scenes/" + name + ".json")));
  if (width) scene.mutable_camera()->set_width(width);
  if (height) scene.mutable_camera()->set_height(height);
  apply_defaults_and_validate(scene);
  return scene;
}

std::shared_ptr<const Scene> build(const v1::Scene& scene, const std::string& base_dir) {
  static std::shared_ptr<Device> device = make_device();
  return build_scene(device, scene, files_relative_to(base_dir.empty() ? source_path("renderer/scenes") : base_dir));
}

RenderResult render(const std::shared_ptr<const Scene>& scene, const std::string& integrator, uint64_t samples,
                    const std::vector<std::pair<std::string, std::string>>& params, uint64_t seed, int threads,
                    int tile_size) {
  auto renderer = Renderer::create(scene, integrator_from_params(integrator, params));
  ImageOptions options;
  options.samples = samples;
  options.seed = seed;
  options.threads = threads;
  options.tile_size = tile_size;
  RenderResult r;
  r.image = render_image(*renderer, options, r.record);
  r.stats = image_stats(r.image);
  return r;
}

RegionMean region_mean(const ImageStats& image, Rect rect) {
  double sum = 0, var = 0;
  int64_t n = 0;
  for (int y = rect.y; y < rect.y + rect.height; ++y)
    for (int x = rect.x; x < rect.x + rect.width; ++x) {
      const size_t i = size_t(y) * image.width + x;
      double m = 0, v = 0;
      for (int c = 0; c < 3; ++c) {
        m += image.rgb[3 * i + c] / 3.0;
        v += image.variance[3 * i + c] / 9.0;  // channels treated as independent: a slight underestimate
      }
      sum += m;
      var += v;
      ++n;
    }
  return {sum / double(n), std::sqrt(var) / double(n)};
}

RegionMean image_mean(const ImageStats& image) { return region_mean(image, {0, 0, image.width, image.height}); }

BatchedRegions render_batched(const std::shared_ptr<const Scene>& scene, const std::string& integrator,
                              const std::vector<std::pair<std::string, std::string>>& params, int batches,
                              uint32_t units_per_batch, int grid_x, int grid_y, uint64_t seed) {
  auto renderer = Renderer::create(scene, integrator_from_params(integrator, params));
  const int w = image_width(*scene), h = image_height(*scene);
  const Rect full{0, 0, w, h};
  TileBuffer all(full);
  BatchedRegions out;
  out.grid_x = grid_x;
  out.grid_y = grid_y;
  std::vector<std::vector<double>> means(size_t(grid_x) * grid_y);
  for (int b = 0; b < batches; ++b) {
    TileBuffer batch(full);
    renderer->render({full, uint64_t(b) * units_per_batch, units_per_batch, seed}, batch, out.record, 0, nullptr);
    all.merge(batch);
    const std::vector<RegionMean> regions = grid_regions(image_stats(batch), grid_x, grid_y);
    for (size_t i = 0; i < regions.size(); ++i) means[i].push_back(regions[i].mean);
  }
  for (const auto& m : means) out.regions.push_back(mean_of_batches(m));
  out.image = image_stats(all);
  return out;
}

std::vector<RegionMean> grid_regions(const ImageStats& image, int grid_x, int grid_y) {
  std::vector<RegionMean> out;
  const int w = image.width, h = image.height;
  for (int gy = 0; gy < grid_y; ++gy)
    for (int gx = 0; gx < grid_x; ++gx)
      out.push_back(region_mean(image, {gx * w / grid_x, gy * h / grid_y, (gx + 1) * w / grid_x - gx * w / grid_x,
                                        (gy + 1) * h / grid_y - gy * h / grid_y}));
  return out;
}

RegionMean mean_of_batches(const std::vector<double>& values) {
  double mean = 0, var = 0;
  for (double v : values) mean += v / double(values.size());
  for (double v : values) var += (v - mean) * (v - mean) / double(values.size() - 1);
  return {mean, std::sqrt(var / double(values.size()))};
}

namespace {
Vec3d operator-(Vec3d a, Vec3d b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
Vec3d operator*(Vec3d a, double s) { return {a.x * s, a.y * s, a.z * s}; }
Vec3d cross(Vec3d a, Vec3d b) { return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; }
Vec3d unit(Vec3d a) { return a * (1 / std::sqrt(a.x * a.x + a.y * a.y + a.z * a.z)); }
Vec3d vec3d(const google::protobuf::RepeatedField<float>& v) { return {v[0], v[1], v[2]}; }
}  // namespace

PinholeReference::PinholeReference(const v1::Camera& camera)
    : position_(vec3d(camera.position())), width_(int(camera.width())), height_(int(camera.height())) {
  forward_ = unit(vec3d(camera.look_at()) - position_);
  const Vec3d right = unit(cross(forward_, vec3d(camera.up())));
  const double half_height = std::tan(0.5 * camera.fov_deg() * M_PI / 180);
  right_ = right * (half_height * width_ / height_);
  up_ = cross(right, forward_) * half_height;
}

Vec3d PinholeReference::direction(double x, double y) const {
  const double sx = 2 * x / width_ - 1, sy = 1 - 2 * y / height_;
  return unit({forward_.x + right_.x * sx + up_.x * sy, forward_.y + right_.y * sx + up_.y * sy,
               forward_.z + right_.z * sx + up_.z * sy});
}

void scale_scene(v1::Scene& scene, float s) {
  auto scale = [s](google::protobuf::RepeatedField<float>* v) {
    for (float& x : *v) x *= s;
  };
  auto* camera = scene.mutable_camera();
  scale(camera->mutable_position());
  scale(camera->mutable_look_at());
  for (auto& shape : *scene.mutable_shapes()) {
    if (shape.has_mesh()) scale(shape.mutable_mesh()->mutable_positions());
    if (shape.has_quad()) {
      scale(shape.mutable_quad()->mutable_corner());
      scale(shape.mutable_quad()->mutable_edge_u());
      scale(shape.mutable_quad()->mutable_edge_v());
    }
    if (shape.has_sphere()) {
      scale(shape.mutable_sphere()->mutable_center());
      shape.mutable_sphere()->set_radius(shape.sphere().radius() * s);
    }
    if (shape.has_transform()) scale(shape.mutable_transform()->mutable_translate());
    if (shape.has_mesh() && !shape.mesh().file().empty()) {
      auto* t = shape.mutable_transform();
      if (t->scale_size() == 0) t->add_scale(1), t->add_scale(1), t->add_scale(1);
      scale(t->mutable_scale());
    }
  }
  for (auto& light : *scene.mutable_lights())
    if (light.has_point()) {
      scale(light.mutable_point()->mutable_position());
      // Irradiance from a point light falls with distance squared.
      for (float& i : *light.mutable_point()->mutable_intensity()) i *= s * s;
    }
}

int run_cli(const std::string& args, std::string* output) {
  const std::string command = std::string(SNELL_CLI) + " " + args + " 2>&1";
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return -1;
  std::string text;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof buffer, pipe)) > 0) text.append(buffer, n);
  const int status = pclose(pipe);
  if (output) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace snell::test
