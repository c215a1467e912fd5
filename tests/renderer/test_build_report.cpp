// "Model only what a scene requires": the loader builds what the scene uses
// and reports it.
#include <gtest/gtest.h>

#include <google/protobuf/util/json_util.h>

#include <map>
#include <regex>
#include <sstream>

#include "support.h"

namespace snell::test {
namespace {

std::vector<std::string> list(const google::protobuf::RepeatedPtrField<std::string>& v) { return {v.begin(), v.end()}; }

TEST(BuildReport, CornellBuildsTrianglesAndQuadsOnly) {
  auto scene = build(example_scene("cornell"));
  const auto& r = build_report(*scene);
  EXPECT_EQ(r.triangles(), 30u);
  EXPECT_EQ(r.quads(), 1u);
  EXPECT_EQ(r.spheres(), 0u);
  EXPECT_EQ(list(r.embree_geometries()), (std::vector<std::string>{"triangles", "quads"}));
  EXPECT_EQ(r.shading_normal_vertices(), 0u);  // no mesh has normals: none stored
  EXPECT_EQ(r.area_lights(), 1u);
  EXPECT_FALSE(r.light_distribution());        // one light: no selection table
  EXPECT_FALSE(r.environment());
  EXPECT_EQ(list(r.materials()), (std::vector<std::string>{"diffuse"}));
  EXPECT_GT(r.bvh_bytes(), 0u);
  std::printf("cornell: BVH %llu bytes, scene arrays %llu bytes, build %.4fs\n", (unsigned long long)r.bvh_bytes(),
              (unsigned long long)r.scene_bytes(), r.build_seconds());
}

TEST(BuildReport, ShadingNormalsOnlyWhereTheMeshHasThem) {
  auto scene = build(example_scene("glass"));
  const auto& r = build_report(*scene);
  EXPECT_EQ(r.shading_normal_vertices(), 642u);  // the blob's OBJ has vn lines; the quads have none
  EXPECT_EQ(list(r.materials()), (std::vector<std::string>{"dielectric", "diffuse"}));
  v1::Scene without = example_scene("glass");
  for (auto& shape : *without.mutable_shapes())
    if (shape.has_mesh()) shape.mutable_mesh()->set_shading_normals(false);
  EXPECT_EQ(build_report(*build(without)).shading_normal_vertices(), 0u);
}

TEST(BuildReport, OneGeometryPerShapeTypeUsed) {
  auto spheres = build(scene_from_json(R"({"shapes": [{"sphere": {"radius": 1}},
      {"sphere": {"center": [3, 0, 0], "radius": 1}}]})"));
  EXPECT_EQ(list(build_report(*spheres).embree_geometries()), (std::vector<std::string>{"spheres"}));
  EXPECT_EQ(build_report(*spheres).spheres(), 2u);
}

TEST(BuildReport, LightTableOnlyForSeveralLights) {
  auto two = build(scene_from_json(R"({"shapes": [{"sphere": {"radius": 1}}],
      "lights": [{"point": {"position": [0, 3, 0], "intensity": [1, 1, 1]}}, {"environment": {}}]})"));
  EXPECT_TRUE(build_report(*two).light_distribution());
  EXPECT_EQ(build_report(*two).point_lights(), 1u);
  EXPECT_TRUE(build_report(*two).environment());
}

// `snell info` prints one "key   value" line per item. Parsed into key ->
// value, and each value into its numbers, so that every figure is compared
// with the build report of the same scene built here.
std::map<std::string, std::string> info_lines(const std::string& out) {
  std::map<std::string, std::string> lines;
  std::istringstream in(out);
  std::string line;
  const std::regex item(R"(^([a-z][a-z ]*[a-z])\s{2,}(.*)$)");
  std::smatch m;
  while (std::getline(in, line)) {
    EXPECT_TRUE(std::regex_match(line, m, item)) << "not a 'key  value' line: " << line;
    if (!m.empty()) lines[m[1]] = m[2];
  }
  return lines;
}
std::vector<double> numbers(const std::string& text) {
  std::vector<double> out;
  const std::regex number(R"([0-9]+(\.[0-9]+)?)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), number); it != std::sregex_iterator(); ++it)
    out.push_back(std::stod(it->str()));
  return out;
}
std::string joined(const google::protobuf::RepeatedPtrField<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

TEST(BuildReport, InfoPrintsTheBuildReport) {
  const std::string path = source_path("renderer/scenes/glass.json");
  const v1::BuildReport r = build_report(*build(example_scene("glass")));
  std::string out;
  ASSERT_EQ(run_cli("info " + path, &out), 0) << out;
  auto lines = info_lines(out);
  for (const char* key : {"scene", "image", "shapes", "vertices", "materials", "lights", "embree", "memory", "time",
                          "photon map"})
    EXPECT_EQ(lines.count(key), 1u) << "no '" << key << "' line in\n" << out;
  EXPECT_EQ(lines.size(), 10u) << out;
  EXPECT_EQ(lines["scene"], path);
  const v1::Scene desc = example_scene("glass");
  EXPECT_EQ(lines["image"], std::to_string(desc.camera().width()) + "x" + std::to_string(desc.camera().height()));
  EXPECT_EQ(numbers(lines["shapes"]), (std::vector<double>{double(r.shapes()), double(r.triangles()), double(r.quads()),
                                                           double(r.spheres()), double(r.degenerate_primitives())}));
  EXPECT_EQ(numbers(lines["vertices"]), (std::vector<double>{double(r.vertices()), double(r.shading_normal_vertices())}));
  EXPECT_EQ(lines["materials"], joined(r.materials()));
  EXPECT_EQ(lines["embree"], joined(r.embree_geometries()));
  // The whole line, built here from the report: counts, environment and table each where they belong.
  EXPECT_EQ(lines["lights"], std::to_string(r.area_lights()) + " area, " + std::to_string(r.point_lights()) +
                                 " point, environment " + (r.environment() ? "yes" : "no") + "; selection table " +
                                 (r.light_distribution() ? "built" : "not needed"));
  // Megabytes with two decimals: within half of the last digit of the report's bytes.
  const std::vector<double> memory = numbers(lines["memory"]);
  ASSERT_EQ(memory.size(), 2u) << lines["memory"];
  EXPECT_NEAR(memory[0], r.bvh_bytes() / 1e6, 0.005 + 1e-9);
  EXPECT_NEAR(memory[1], r.scene_bytes() / 1e6, 0.005 + 1e-9);
  const std::vector<double> times = numbers(lines["time"]);
  ASSERT_EQ(times.size(), 2u) << lines["time"];
  EXPECT_NE(lines["photon map"].find("none"), std::string::npos) << "a path-traced scene builds no photon map";

  // --json is the report itself: every count equal to the one built here.
  ASSERT_EQ(run_cli("info --json " + path, &out), 0) << out;
  v1::BuildReport printed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(out, &printed).ok()) << out;
  printed.clear_load_seconds();
  printed.clear_build_seconds();
  v1::BuildReport expected = r;
  expected.clear_load_seconds();
  expected.clear_build_seconds();
  EXPECT_EQ(printed.SerializeAsString(), expected.SerializeAsString())
      << "printed:\n" << printed.DebugString() << "built here:\n" << expected.DebugString();

  // With pm it builds pass 1's map: 20000 photons emitted, and as many stored
  // as the same pass stores here (maps depend only on scene, seed 0, pass).
  ASSERT_EQ(run_cli("info " + path + " --integrator pm --param photons_per_pass=20000", &out), 0) << out;
  lines = info_lines(out);
  const RenderResult pm = render(build(example_scene("glass", 16, 12)), "pm", 1, {{"photons_per_pass", "20000"}}, 0);
  const std::vector<double> map = numbers(lines["photon map"]);
  ASSERT_EQ(map.size(), 4u) << lines["photon map"];  // emitted, stored, MB, build seconds
  EXPECT_EQ(map[0], 20000);
  EXPECT_EQ(map[1], double(pm.record.photons_stored()));
  EXPECT_NEAR(map[2], pm.record.photon_map_bytes() / 1e6, 0.005 + 1e-9);
  const std::vector<double> gather = numbers(lines["gather"]);
  ASSERT_EQ(gather.size(), 1u) << lines["gather"];
  EXPECT_GT(gather[0], 0);
}

}  // namespace
}  // namespace snell::test
