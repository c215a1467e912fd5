// Bad input is rejected with the path of the offending field, and the CLI
// exits with code 2. The cases are shared with the coordinator's validator
// (tests/data/bad_scenes/cases.json).
#include <google/protobuf/struct.pb.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <png.h>

#include <cmath>
#include <fstream>

#include "integrators/registry.h"
#include "schema/json.h"
#include "schema/rules.h"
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

// One rule, one wording: a bound is printed as the schema states it, integers as
// integers, and a value outside its type's range breaks the rule's bound.
TEST(Wording, BoundsReadAsTheSchemaStatesThem) {
  EXPECT_EQ(must_be(">=", 1), "must be >= 1");
  EXPECT_EQ(must_be("<=", 1048576), "must be <= 1048576");
  EXPECT_EQ(must_be("<=", 1e12), "must be <= 1000000000000");
  EXPECT_EQ(must_be(">=", 0.001), "must be >= 0.001");
  EXPECT_EQ(must_be(">", 0), "must be > 0");
  const auto message_of = [](const std::string& json) {
    try {
      v1::Scene scene = parse_scene_json(json);
      apply_defaults_and_validate(scene);
    } catch (const InputError& e) {
      return e.field() + ": " + e.message();
    }
    return std::string("accepted");
  };
  const std::string shapes = R"("shapes": [{"sphere": {"radius": 1}}])";
  for (const char* width : {"-5", "0"})
    EXPECT_EQ(message_of(std::string(R"({"camera": {"width": )") + width + "}, " + shapes + "}"),
              "camera.width: must be >= 1");
  EXPECT_EQ(message_of(R"({"camera": {"width": 1e10}, )" + shapes + "}"), "camera.width: must be <= 16384");
  EXPECT_EQ(message_of(R"({"camera": {"width": 2.5}, )" + shapes + "}"), "camera.width: must be an integer");
  EXPECT_EQ(message_of(R"({"camera": {"fovDeg": "wide"}, )" + shapes + "}"), "camera.fov_deg: must be a number");
  // protobuf's parser takes any string for a bool ("yes" as true); the strict pass does not
  EXPECT_EQ(message_of(R"({"shapes": [{"sphere": {"radius": 1}, "emission": {"radiance": [1, 1, 1], "twoSided": "yes"}}]})"),
            "shapes[0].emission.two_sided: must be true or false");
  EXPECT_EQ(message_of("[]"), ": must be a JSON object");
}

// One registration per integrator, and it is the Integrator oneof's field: the
// name, parameters and facts come from scene.proto.
TEST(Registry, EveryFieldOfTheIntegratorOneofIsRegisteredOnce) {
  const auto* kind = v1::Integrator::descriptor()->FindOneofByName("kind");
  ASSERT_EQ(size_t(kind->field_count()), integrators().size());
  for (int i = 0; i < kind->field_count(); ++i) {
    const std::string name = kind->field(i)->name();
    EXPECT_EQ(integrators()[i].name, name);
    EXPECT_FALSE(integrator_facts(name).unit().empty()) << name;
    v1::Integrator config;
    EXPECT_EQ(integrator_params(config, name)->GetDescriptor(), kind->field(i)->message_type());
    EXPECT_EQ(integrator_name(config), name);
  }
  EXPECT_THROW(integrator_facts("bdpt"), InputError);
}

TEST(GoodScenes, ExamplesLoad) {
  for (const char* name : {"cornell", "underwater", "underwater_reverse", "glass", "caustic_corner"}) {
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

// The PNG is decoded here by libpng (not OpenImageIO, which wrote it) and checked
// against the sRGB transfer function written out below: its size, and a pixel of
// each of two regions whose linear value is exact. A black-bodied emitter fills
// the top of the view and the sky the rest, both seen directly by camera rays,
// so every sample of a pixel there is exactly that radiance. The colours sit off
// rounding boundaries (e.g. 0.25 -> 136.96 -> 137), one is in sRGB's linear
// segment, one is over 1 (clamped). Shown to fail: with write_png() writing the
// linear values (no sRGB curve) the sky pixels were (64, 13, 153) and the
// emitter's (255, 1, 0).
struct Png {
  uint32_t width = 0, height = 0;
  std::vector<uint8_t> rgb;
};
Png decode_png(const std::string& path) {
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  Png out;
  if (!png_image_begin_read_from_file(&image, path.c_str())) return out;
  image.format = PNG_FORMAT_RGB;
  out.rgb.resize(PNG_IMAGE_SIZE(image));
  if (!png_image_finish_read(&image, nullptr, out.rgb.data(), 0, nullptr)) return {};
  out.width = image.width;
  out.height = image.height;
  return out;
}
int srgb_byte(double linear) {
  const double v = std::clamp(linear, 0.0, 1.0);
  const double s = v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1 / 2.4) - 0.055;
  return int(std::lround(s * 255));
}

TEST(Cli, PngIsTheSrgbImageAtItsSize) {
  const std::string scene_path = scratch_dir() + "/png-scene.json";
  std::ofstream(scene_path) << R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "width": 48, "height": 32},
    "shapes": [{"quad": {"corner": [-5, 0.2, -1], "edge_u": [10, 0, 0], "edge_v": [0, 5, 0]},
                "material": {"diffuse": {"reflectance": [0, 0, 0]}}, "emission": {"radiance": [2, 0.002, 0]}}],
    "lights": [{"environment": {"radiance": [0.25, 0.05, 0.6]}}]})";
  const std::string png = scratch_dir() + "/png-test.png";
  std::string output;
  ASSERT_EQ(run_cli("render " + scene_path + " --spp 4 -q -o " + png, &output), 0) << output;
  const Png image = decode_png(png);
  ASSERT_EQ(image.width, 48u) << "not a PNG libpng reads";
  ASSERT_EQ(image.height, 32u);
  auto pixel = [&](uint32_t x, uint32_t y) {
    const uint8_t* p = &image.rgb[3 * (size_t(y) * image.width + x)];
    return std::vector<int>{p[0], p[1], p[2]};
  };
  const std::vector<int> emitter{srgb_byte(2), srgb_byte(0.002), srgb_byte(0)};
  const std::vector<int> sky{srgb_byte(0.25), srgb_byte(0.05), srgb_byte(0.6)};
  EXPECT_EQ(emitter, (std::vector<int>{255, 7, 0}));  // the curve above, evaluated by hand
  EXPECT_EQ(sky, (std::vector<int>{137, 63, 203}));
  for (uint32_t x : {0u, 23u, 47u}) {
    EXPECT_EQ(pixel(x, 0), emitter) << "top row, x " << x;  // image row 0 is the top (+y)
    EXPECT_EQ(pixel(x, 31), sky) << "bottom row, x " << x;
  }
}

}  // namespace
}  // namespace snell::test
