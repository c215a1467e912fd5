// "Model only what a scene requires": the loader builds what the scene uses
// and reports it.
#include <gtest/gtest.h>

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

TEST(BuildReport, InfoPrintsWhatWasBuilt) {
  std::string out;
  ASSERT_EQ(run_cli("info " + source_path("renderer/scenes/glass.json"), &out), 0) << out;
  for (const char* s : {"triangles", "shading normals stored", "BVH", "load", "build", "dielectric"})
    EXPECT_NE(out.find(s), std::string::npos) << s << "\n" << out;
  ASSERT_EQ(run_cli("info " + source_path("renderer/scenes/glass.json") +
                        " --integrator pm --param photons_per_pass=20000",
                    &out),
            0)
      << out;
  for (const char* s : {"photons", "photon map", "gather"}) EXPECT_NE(out.find(s), std::string::npos) << s << "\n" << out;
}

}  // namespace
}  // namespace snell::test
