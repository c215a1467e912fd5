// Bad input is rejected with the path of the offending field, and the CLI
// exits with code 2. The cases are shared with the coordinator's validator
// (tests/data/bad_scenes/cases.json).
#include <google/protobuf/struct.pb.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "schema/json.h"
#include "support.h"

namespace snell::test {
namespace {

const std::string kBadDir = "tests/data/bad_scenes";

struct BadCase {
  std::string file, field, contains;
};

std::vector<BadCase> bad_cases() {
  const auto manifest = nlohmann::json::parse(read_file(source_path(kBadDir + "/cases.json")));
  std::vector<BadCase> cases;
  for (const auto& c : manifest["cases"])
    cases.push_back({c["file"], c["field"], c.value("message_contains", std::string())});
  return cases;
}

class BadScene : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadScene, RejectedWithFieldPath) {
  const BadCase& c = GetParam();
  try {
    const v1::Scene scene = scene_from_json(read_file(source_path(kBadDir + "/" + c.file)));
    build(scene, source_path(kBadDir));
    FAIL() << c.file << " was accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), c.field) << e.what();
    EXPECT_NE(std::string(e.what()).find(c.contains), std::string::npos) << e.what();
  }
}

TEST_P(BadScene, CliExitsWithCodeTwo) {
  const BadCase& c = GetParam();
  std::string output;
  EXPECT_EQ(run_cli("info " + source_path(kBadDir + "/" + c.file), &output), 2) << output;
  if (!c.field.empty()) EXPECT_NE(output.find(c.field + ":"), std::string::npos) << output;
}

INSTANTIATE_TEST_SUITE_P(Cases, BadScene, ::testing::ValuesIn(bad_cases()), [](const auto& info) {
  std::string name = info.param.file.substr(0, info.param.file.find('.'));
  return name;
});

// NaN and Infinity, as strings (which protobuf's JSON mapping accepts) or
// bare (which JSON does not), and a number that overflows a double: `snell
// render` names the field and exits 2.
TEST(Cli, NonFiniteValuesNameTheirField) {
  struct Bad {
    std::string file, expected;
  };
  for (const Bad& b : std::vector<Bad>{{"nan_position.json", "camera.position[1]: must be finite"},
                                       {"infinity_string.json", "shapes[0].emission.radiance[2]: must be finite"},
                                       {"nan_literal.json", "camera.fov_deg: must be finite (NaN is not a JSON number)"},
                                       {"infinity_literal.json", "camera.position[1]: must be finite (-Infinity"},
                                       {"double_overflow.json", "shapes[0].sphere.radius: must be finite (1e400 overflows"}}) {
    std::string output;
    EXPECT_EQ(run_cli("render " + source_path(kBadDir + "/" + b.file) + " -q -o /tmp/snell-nan-test.exr", &output), 2)
        << b.file << "\n" << output;
    EXPECT_NE(output.find(b.expected), std::string::npos) << b.file << "\n" << output;
  }
}

// kMaxJsonDepth at its size. google.protobuf.Value nests arrays freely, so
// only the bound stops it; the scene's own messages refuse an array in an array.
TEST(StrictJson, NestingIsBoundedAt32Levels) {
  const auto nested = [](int n) { return std::string(size_t(n), '[') + std::string(size_t(n), ']'); };
  google::protobuf::Value value;
  EXPECT_NO_THROW(parse_json_strict(nested(kMaxJsonDepth), value));
  try {
    parse_json_strict(nested(kMaxJsonDepth + 1), value, "params");
    FAIL() << "33 levels were accepted";
  } catch (const InputError& e) {
    std::string path = "params";
    for (int i = 0; i < kMaxJsonDepth; ++i) path += "[0]";
    EXPECT_EQ(e.field(), path);
    EXPECT_EQ(e.message(), "nested deeper than 32 levels of objects and arrays");
  }
  v1::Scene scene;
  EXPECT_THROW(parse_json_strict(R"({"shapes": [[]]})", scene), InputError);
}

TEST(StrictJson, MalformedJsonSaysWhere) {
  v1::Scene scene;
  try {
    parse_json_strict("{\n  \"shapes\": [}", scene);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "");
    EXPECT_NE(e.message().find("malformed JSON at line 2, column 14"), std::string::npos) << e.message();
  }
}

TEST(GoodScenes, ExamplesLoad) {
  for (const char* name : {"cornell", "underwater", "underwater_reverse", "glass"}) {
    std::string output;
    EXPECT_EQ(run_cli(std::string("info ") + source_path(std::string("renderer/scenes/") + name + ".json"), &output), 0)
        << output;
  }
}

// Everything but the geometry has a default: one mesh and one light render.
TEST(GoodScenes, OneMeshAndOneLightRender) {
  const std::string json = R"({
    "shapes": [{"mesh": {"positions": [-1, 0, 0, 1, 0, 0, 0, 1.5, 0], "indices": [0, 1, 2]}}],
    "lights": [{"point": {"position": [0, 0.5, 3], "intensity": [10, 10, 10]}}]})";
  const v1::Scene scene = scene_from_json(json);
  EXPECT_EQ(scene.camera().width(), 512u);
  EXPECT_FLOAT_EQ(scene.camera().fov_deg(), 40.0f);
  EXPECT_TRUE(scene.shapes(0).material().has_diffuse());
  auto built = build(scene);
  const RenderResult r = render(built, "pt", 1);
  // The automatic camera frames the triangle: the image centre sees it lit.
  const size_t centre = size_t(256) * 512 + 256;
  EXPECT_GT(r.stats.rgb[3 * centre], 0.0f);
}

TEST(GoodScenes, NoLightMeansWhiteSky) {
  const v1::Scene scene = scene_from_json(R"({"shapes": [{"sphere": {"radius": 1}}]})");
  ASSERT_EQ(scene.lights_size(), 1);
  EXPECT_TRUE(scene.lights(0).has_environment());
}

TEST(Cli, BadParametersExitTwoWithTheirName) {
  const std::string scene = source_path("renderer/scenes/cornell.json");
  struct Bad {
    std::string args, expected;
  };
  for (const Bad& b : std::vector<Bad>{{"--param splt=4", "params.splt"},
                                       {"--param split=0", "params.split: must be >= 1"},
                                       {"--param split=lots", "params.split"},
                                       {"--param eta_scaling=maybe", "params.eta_scaling"},
                                       {"--integrator bdpt", "integrator: unknown integrator 'bdpt'"},
                                       {"--integrator pm --param alpha=0", "params.alpha: must be > 0"},
                                       {"--integrator pm --param alpha=NaN", "params.alpha: must be finite"},
                                       {"--integrator pm --param alpha=inf", "params.alpha: must be finite"},
                                       {"--integrator pm --param radius=1e999", "params.radius: must be finite"},
                                       {"--param split", "params: expected name=value"},
                                       {"--spp 0", "--spp"},
                                       {"-o /tmp/snell-test-out.tiff", "output: unsupported image type"}}) {
    std::string output;
    EXPECT_EQ(run_cli("render " + scene + " -q " + b.args, &output), 2) << b.args << "\n" << output;
    EXPECT_NE(output.find(b.expected), std::string::npos) << b.args << "\n" << output;
  }
}

TEST(Cli, HelpDocumentsEveryParameterWithItsDefault) {
  std::string output;
  EXPECT_EQ(run_cli("render --help", &output), 0);
  for (const char* p : {"max_depth (uint, default 12)", "rr_depth (uint, default 8)", "split (uint, default 4)",
                        "eta_scaling (bool, default true)", "photons_per_pass (uint, default 100000)",
                        "alpha (float, default 0.6667)", "nee (bool, default true)", "--threads", "--seed",
                        "--tile-size"})
    EXPECT_NE(output.find(p), std::string::npos) << p << "\n" << output;
}

TEST(Cli, RendersExrAndPng) {
  const std::string scene = source_path("tests/data/bad_scenes/../../../renderer/scenes/cornell.json");
  std::string output;
  ASSERT_EQ(run_cli("render " + scene + " --spp 1 -q -o /tmp/snell-cli-test.exr --stats /tmp/snell-cli-test.json",
                    &output),
            0)
      << output;
  const ImageStats exr = read_exr("/tmp/snell-cli-test.exr");
  EXPECT_EQ(exr.width, 256);
  EXPECT_EQ(exr.samples[0], 1.0f);
  const auto stats = nlohmann::json::parse(read_file("/tmp/snell-cli-test.json"));
  EXPECT_EQ(stats["integrator"], "pt");
  EXPECT_EQ(stats["camera_paths"], std::to_string(256 * 256));
  EXPECT_EQ(stats["photon_maps_built"], "0");
  EXPECT_TRUE(stats.contains("nonfinite_samples"));
  ASSERT_EQ(run_cli("render " + scene + " --spp 1 -q -o /tmp/snell-cli-test.png", &output), 0) << output;
}

}  // namespace
}  // namespace snell::test
