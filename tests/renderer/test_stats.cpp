// The stats record `snell render --stats FILE` writes (README, "Rendering from
// the command line"): camera paths, rays, photon counts and the build report,
// each against a count the test derives from a scene where every path is
// known in advance.
#include <gtest/gtest.h>

#include <google/protobuf/util/json_util.h>

#include <cstdio>
#include <fstream>

#include "support.h"

namespace snell::test {
namespace {

constexpr int kWidth = 12, kHeight = 10;
constexpr uint64_t kPixels = uint64_t(kWidth) * kHeight;

// The camera at the centre of a closed diffuse sphere (reflectance 0.5) with a
// point light there too. Every camera ray hits the sphere; every light sample
// reaches a point that sees the light (same side, cos > 0, f > 0), so each
// one traces a shadow ray; and every diffuse bounce stays inside and hits the
// sphere again. Every photon from the light hits the sphere.
const char* kInsideSphere = R"({
  "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 60, "width": 12, "height": 10},
  "shapes": [{"sphere": {"radius": 1}, "material": {"diffuse": {"reflectance": [0.5, 0.5, 0.5]}}}],
  "lights": [{"point": {"position": [0, 0, 0], "intensity": [1, 1, 1]}}]})";

// The camera looks away from the only shape: every camera ray misses.
const char* kLookingAway = R"({
  "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 30, "width": 12, "height": 10},
  "shapes": [{"sphere": {"center": [0, 0, 10], "radius": 1}}],
  "lights": [{"environment": {"radiance": [0.5, 0.5, 0.5]}}]})";

// Render `json` with the CLI and read back the stats record it wrote.
v1::RenderStats cli_stats(const std::string& name, const char* json, const std::string& args) {
  const std::string dir = scratch_dir();
  const std::string scene = dir + "stats_" + name + ".json", stats = dir + "stats_" + name + ".stats.json";
  std::ofstream(scene) << json;
  std::remove(stats.c_str());
  std::string out;
  EXPECT_EQ(run_cli("render " + scene + " -q --threads 2 -o " + dir + "stats_" + name + ".exr --stats " + stats + " " +
                        args,
                    &out),
            0)
      << out;
  v1::RenderStats record;
  const std::string text = read_file(stats);
  // Field names must be the schema's (snake_case, as the README lists them):
  // an unknown field fails the parse.
  EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(text, &record).ok()) << text;
  std::printf("%s (%s): %llu camera paths, %llu rays, %.3f s, %.3g rays/s\n", name.c_str(), args.c_str(),
              (unsigned long long)record.camera_paths(), (unsigned long long)record.rays(), record.seconds(),
              record.rays_per_second());
  return record;
}

void expect_common(const v1::RenderStats& s, const char* integrator, uint64_t samples) {
  EXPECT_EQ(s.integrator(), integrator);
  EXPECT_EQ(s.samples(), samples);
  EXPECT_EQ(s.nonfinite_samples(), 0u);
  EXPECT_GT(s.seconds(), 0);
  // rays/s is rays over the render's seconds (both doubles in the record).
  EXPECT_NEAR(s.rays_per_second() * s.seconds(), double(s.rays()), 1e-9 * double(s.rays()));
  EXPECT_EQ(s.build().spheres(), 1u);
  EXPECT_EQ(s.build().shapes(), 1u);
}

// A path tracer's path of max_depth d (rr_depth beyond it, so Russian roulette
// never ends one early) traces the camera ray, then at the first bounce
// `split` continuations of d - 1 segments, each with one shadow ray per
// vertex before the last: 1 + split * 2 (d - 1) rays per camera path.
TEST(Stats, PathTracerRaysFollowFromDepthAndSplit) {
  const uint64_t spp = 3, split = 3;
  for (const uint64_t depth : {1u, 2u, 5u}) {
    const v1::RenderStats s =
        cli_stats("pt_depth" + std::to_string(depth), kInsideSphere,
                  "--integrator pt --spp " + std::to_string(spp) + " --param max_depth=" + std::to_string(depth) +
                      " --param rr_depth=64 --param split=" + std::to_string(split));
    expect_common(s, "pt", spp);
    EXPECT_EQ(s.build().point_lights(), 1u);
    EXPECT_EQ(s.camera_paths(), kPixels * spp);
    EXPECT_EQ(s.rays(), kPixels * spp * (1 + split * 2 * (depth - 1))) << "max_depth " << depth;
    EXPECT_EQ(s.photons_emitted(), 0u);
    EXPECT_EQ(s.photon_maps_built(), 0u);
  }
}

// A camera ray that meets nothing is one ray and ends the path.
TEST(Stats, EscapingCameraRaysCountOnce) {
  const v1::RenderStats s = cli_stats("pt_away", kLookingAway, "--integrator pt --spp 5");
  expect_common(s, "pt", 5);
  EXPECT_EQ(s.camera_paths(), kPixels * 5);
  EXPECT_EQ(s.rays(), kPixels * 5);
}

// The photon mapper with max_depth 1 and photons for direct light (nee=false):
// each camera path is one ray, each photon one ray that lands on the sphere
// and is stored. K passes of N photons and 2 camera paths per pixel and pass:
// K N photons emitted and stored, K maps, rays = 2 K pixels + K N. The map
// holds at least its photons: position, direction, normal and flux, 12 bytes
// each.
TEST(Stats, PhotonMapperCountsPhotonsAndMaps) {
  const uint64_t passes = 3, photons = 5000;
  const v1::RenderStats s = cli_stats("pm", kInsideSphere,
                                      "--integrator pm --passes 3 --param photons_per_pass=5000 --param max_depth=1 "
                                      "--param nee=false --param spp_per_pass=2");
  expect_common(s, "pm", passes);
  EXPECT_EQ(s.camera_paths(), kPixels * passes * 2);
  EXPECT_EQ(s.photons_emitted(), passes * photons);
  EXPECT_EQ(s.photons_stored(), passes * photons);
  EXPECT_EQ(s.photon_maps_built(), passes);
  EXPECT_EQ(s.rays(), kPixels * passes * 2 + passes * photons);
  EXPECT_GE(s.photon_map_bytes(), photons * 4 * 12);
  EXPECT_GT(s.photon_build_seconds(), 0);
  EXPECT_GT(s.gather_seconds(), 0);
}

}  // namespace
}  // namespace snell::test
