// Helpers shared by the renderer tests: scenes from JSON text, whole-image
// renders, and region statistics with standard errors.
#pragma once

#include <string>
#include <vector>

#include "snell/image.h"
#include "snell/render.h"
#include "snell/scene.h"

namespace snell::test {

std::string source_path(const std::string& relative);
std::string read_file(const std::string& path);
// A directory of this test process's own (made once, under the system's
// temporary directory), ending in '/': several test runs may share the machine.
const std::string& scratch_dir();

// Parse, default and validate a scene given as JSON text.
v1::Scene scene_from_json(const std::string& json);
// A scene from renderer/scenes/, optionally at another resolution.
v1::Scene example_scene(const std::string& name, int width = 0, int height = 0);
std::shared_ptr<const Scene> build(const v1::Scene& scene, const std::string& base_dir = "");

struct RenderResult {
  TileBuffer image;
  ImageStats stats;
  v1::RenderStats record;
};
RenderResult render(const std::shared_ptr<const Scene>& scene, const std::string& integrator, uint64_t samples,
                    const std::vector<std::pair<std::string, std::string>>& params = {}, uint64_t seed = 1,
                    int threads = 0, int tile_size = 32);

// Mean of the channel average over a rectangle and its standard error, from
// the per-pixel variance of the mean (pixels are independent estimates).
struct RegionMean {
  double mean = 0;
  double standard_error = 0;
};
RegionMean region_mean(const ImageStats& image, Rect rect);
RegionMean image_mean(const ImageStats& image);

// Region means estimated from independent batches of sample units (spp for
// pt, passes for pm). Photon mapping correlates the pixels of a pass, so a
// standard error from per-pixel variances would be too small; the spread of
// batch means is honest for both integrators.
struct BatchedRegions {
  int grid_x = 0, grid_y = 0;
  std::vector<RegionMean> regions;  // row-major over the grid
  ImageStats image;                 // all batches together
  v1::RenderStats record;
};
// The regions of a grid_x x grid_y grid over the image, row-major.
std::vector<RegionMean> grid_regions(const ImageStats& image, int grid_x, int grid_y);
// The mean of independent batch estimates and its standard error, from their spread.
RegionMean mean_of_batches(const std::vector<double>& values);
BatchedRegions render_batched(const std::shared_ptr<const Scene>& scene, const std::string& integrator,
                              const std::vector<std::pair<std::string, std::string>>& params, int batches,
                              uint32_t units_per_batch, int grid_x, int grid_y, uint64_t seed = 7);

// The camera of scene.proto in double, written from its documentation (a
// pinhole at `position` looking at `look_at`, vertical field of view fov_deg,
// image y down, pixel (x, y) spanning [x, x + 1) x [y, y + 1)), not from the
// renderer's Camera, for expected values that integrate over pixels. The
// camera must give position and look_at.
struct Vec3d {
  double x = 0, y = 0, z = 0;
};
class PinholeReference {
 public:
  explicit PinholeReference(const v1::Camera& camera);
  Vec3d position() const { return position_; }
  Vec3d direction(double x, double y) const;  // unit, through image position (x, y) in pixels

 private:
  Vec3d position_, forward_, right_, up_;  // right_ and up_ span half the image plane at distance 1
  int width_, height_;
};

// Scale the whole scene (geometry, camera, point lights) by s about the origin.
void scale_scene(v1::Scene& scene, float s);

// Run the CLI with arguments; returns its exit code and fills output (stdout+stderr).
int run_cli(const std::string& args, std::string* output = nullptr);

}  // namespace snell::test
