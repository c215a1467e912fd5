// Meshes from files (README, "Scenes": OBJ, PLY and other formats through
// Assimp, with optional vertex normals). The test writes one small mesh in
// OBJ, ASCII PLY and binary PLY, loads each through a scene, and checks what
// was built against the geometry it wrote: the triangle count after
// triangulating a quad face, the normals kept or dropped, ray hits where the
// mesh is and misses where it is not, the shading normal interpolated
// between the file's normals, and a render equal to the same mesh given
// inline. (Formats are being restricted to an allow-list: OBJ and PLY are
// the two this test covers.)
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>

#include "scene/scene.h"
#include "support.h"

namespace snell::test {
namespace {

// In the plane z = 0: a square (one quad face, to be triangulated) and a
// triangle on its right. Normals are affine in position, n(x, y) = (a x,
// sqrt(3) a y, 1), so that their barycentric interpolation is n(p) on either
// diagonal of the quad, and the shading normal at p is n(p) / |n(p)|. They
// have the same length at all five vertices (a^2 x^2 + 3 a^2 y^2 = 4 a^2), so
// normalising them at load (as the renderer does) keeps them affine.
constexpr float kA = 0.5f;
const float kPositions[5][3] = {{-1, -1, 0}, {1, -1, 0}, {1, 1, 0}, {-1, 1, 0}, {2, 0, 0}};
const std::vector<std::vector<int>> kFaces = {{0, 1, 2, 3}, {1, 4, 2}};  // counter-clockwise seen from +z

std::array<float, 3> normal_at(float x, float y) { return {kA * x, std::sqrt(3.0f) * kA * y, 1}; }

std::string obj(bool normals) {
  std::string s = "# a square and a triangle\n";
  char line[128];
  for (const auto& p : kPositions) {
    std::snprintf(line, sizeof line, "v %g %g %g\n", p[0], p[1], p[2]);
    s += line;
  }
  if (normals)
    for (const auto& p : kPositions) {
      const auto n = normal_at(p[0], p[1]);
      std::snprintf(line, sizeof line, "vn %.9g %.9g %.9g\n", n[0], n[1], n[2]);
      s += line;
    }
  for (const auto& f : kFaces) {
    s += "f";
    for (int i : f) s += normals ? " " + std::to_string(i + 1) + "//" + std::to_string(i + 1) : " " + std::to_string(i + 1);
    s += "\n";
  }
  return s;
}

std::string ply(bool binary) {
  std::string s = std::string("ply\nformat ") + (binary ? "binary_little_endian" : "ascii") +
                  " 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
                  "property float nx\nproperty float ny\nproperty float nz\nelement face 2\n"
                  "property list uchar int vertex_indices\nend_header\n";
  for (const auto& p : kPositions) {
    const auto n = normal_at(p[0], p[1]);
    const float v[6] = {p[0], p[1], p[2], n[0], n[1], n[2]};
    if (binary) {
      s.append(reinterpret_cast<const char*>(v), sizeof v);  // x86-64 is little-endian
    } else {
      char line[160];
      std::snprintf(line, sizeof line, "%.9g %.9g %.9g %.9g %.9g %.9g\n", v[0], v[1], v[2], v[3], v[4], v[5]);
      s += line;
    }
  }
  for (const auto& f : kFaces) {
    if (binary) {
      s.push_back(char(f.size()));
      for (int i : f) s.append(reinterpret_cast<const char*>(&i), sizeof i);
    } else {
      s += std::to_string(f.size());
      for (int i : f) s += " " + std::to_string(i);
      s += "\n";
    }
  }
  return s;
}

// The same mesh inline: the quad split on its 0-2 diagonal. Every text form
// prints floats with 9 digits, which round-trip exactly.
std::string inline_mesh() {
  std::string positions, normals;
  for (const auto& p : kPositions) {
    const auto n = normal_at(p[0], p[1]);
    char buf[128];
    std::snprintf(buf, sizeof buf, "%s%g, %g, %g", positions.empty() ? "" : ", ", p[0], p[1], p[2]);
    positions += buf;
    std::snprintf(buf, sizeof buf, "%s%.9g, %.9g, %.9g", normals.empty() ? "" : ", ", n[0], n[1], n[2]);
    normals += buf;
  }
  return R"({"positions": [)" + positions + R"(], "normals": [)" + normals +
         R"(], "indices": [0, 1, 2, 0, 2, 3, 1, 4, 2]})";
}

// The mesh lit by a point light above it, seen from above at an angle.
std::string scene_with(const std::string& mesh) {
  return R"({"camera": {"position": [0.3, -2.5, 3], "look_at": [0.4, 0, 0], "fov_deg": 60, "width": 24, "height": 16},
    "shapes": [{"mesh": )" + mesh + R"(, "material": {"diffuse": {"reflectance": [0.7, 0.7, 0.7]}}}],
    "lights": [{"point": {"position": [0.5, 0.2, 2], "intensity": [4, 4, 4]}}]})";
}

std::string write_mesh(const std::string& name, const std::string& bytes) {
  std::ofstream(scratch_dir() + name, std::ios::binary) << bytes;
  return R"({"file": ")" + name + R"("})";
}

// Inside the square or the triangle (|y| <= 2 - x for 1 <= x <= 2), at least
// `margin` from every edge; or at least `margin` outside both.
bool inside(float x, float y, float margin) {
  const bool square = std::fabs(x) < 1 - margin && std::fabs(y) < 1 - margin;
  const bool triangle = x > 1 + margin && std::fabs(y) < 2 - x - std::sqrt(2.0f) * margin;
  return square || triangle;
}
bool outside(float x, float y, float margin) {
  const bool near_square = std::fabs(x) < 1 + margin && std::fabs(y) < 1 + margin;
  const bool near_triangle = x > 1 - margin && std::fabs(y) < 2 - x + std::sqrt(2.0f) * margin;
  return !near_square && !near_triangle;
}

struct Loaded {
  std::string name;
  std::string mesh;  // the scene's mesh field
  bool normals;
};

TEST(MeshFiles, ObjAndPlyLoadTheGeometryTheyHold) {
  const std::vector<Loaded> files = {
      {"OBJ with normals", write_mesh("mesh_files.obj", obj(true)), true},
      {"OBJ without normals", write_mesh("mesh_files_flat.obj", obj(false)), false},
      {"ASCII PLY", write_mesh("mesh_files_ascii.ply", ply(false)), true},
      {"binary PLY", write_mesh("mesh_files_binary.ply", ply(true)), true},
  };
  const auto reference = build(scene_from_json(scene_with(inline_mesh())));
  for (const Loaded& f : files) {
    SCOPED_TRACE(f.name);
    const auto scene = build(scene_from_json(scene_with(f.mesh)), scratch_dir());
    const v1::BuildReport& r = build_report(*scene);
    EXPECT_EQ(r.triangles(), 3u) << "a quad face and a triangle face";
    EXPECT_EQ(r.vertices(), 5u);
    EXPECT_EQ(r.shading_normal_vertices(), f.normals ? 5u : 0u);
    EXPECT_EQ(r.degenerate_primitives(), 0u);
    EXPECT_EQ(std::vector<float>(r.bounds_min().begin(), r.bounds_min().end()), (std::vector<float>{-1, -1, 0}));
    EXPECT_EQ(std::vector<float>(r.bounds_max().begin(), r.bounds_max().end()), (std::vector<float>{2, 1, 0}));

    // Rays straight down on a grid: hits at t = 3 inside, misses outside.
    int hits = 0, misses = 0;
    double worst_ns = 0;
    for (float y = -1.45f; y < 1.5f; y += 0.1f)
      for (float x = -1.45f; x < 2.5f; x += 0.1f) {
        SurfaceHit hit;
        const bool got = scene->intersect({{x, y, 3}, {0, 0, -1}, kInf}, &hit);
        if (inside(x, y, 0.02f)) {
          ASSERT_TRUE(got) << "no hit at " << x << ", " << y;
          ++hits;
          EXPECT_NEAR(hit.t, 3, 1e-5);
          EXPECT_NEAR(hit.p.x, x, 1e-5);
          EXPECT_NEAR(hit.p.y, y, 1e-5);
          EXPECT_EQ(hit.ng.z, 1.0f) << "counter-clockwise faces seen from +z face +z";
          const auto n = normal_at(x, y);
          const double len = std::sqrt(double(n[0]) * n[0] + double(n[1]) * n[1] + double(n[2]) * n[2]);
          const double want[3] = {f.normals ? n[0] / len : 0, f.normals ? n[1] / len : 0, f.normals ? n[2] / len : 1};
          for (int i = 0; i < 3; ++i) worst_ns = std::max(worst_ns, std::fabs(hit.ns[i] - want[i]));
        } else if (outside(x, y, 0.02f)) {
          EXPECT_FALSE(got) << "a hit at " << x << ", " << y << " where the mesh is not";
          ++misses;
        }
      }
    std::printf("%s: %d hits, %d misses on the grid; worst shading normal component off by %.2e\n", f.name.c_str(),
                hits, misses, worst_ns);
    EXPECT_GT(hits, 400);
    EXPECT_GT(misses, 400);
    // Float interpolation and normalisation: a few ulp.
    EXPECT_LT(worst_ns, 1e-6);

    // The render equals the inline mesh's bit for bit: the same triangles in
    // the same order, the same normals and winding. (The mesh without normals
    // is shaded flat, so it differs.)
    if (!f.normals) continue;
    const RenderResult a = render(scene, "pt", 8), b = render(reference, "pt", 8);
    size_t differ = 0;
    for (size_t i = 0; i < a.stats.rgb.size(); ++i) differ += a.stats.rgb[i] != b.stats.rgb[i];
    std::printf("%s: render vs inline mesh, %zu of %zu values differ (image mean %.4f)\n", f.name.c_str(), differ,
                a.stats.rgb.size(), image_mean(a.stats).mean);
    EXPECT_EQ(differ, 0u);
    EXPECT_GT(image_mean(a.stats).mean, 0.01);
  }
}

// A file whose normals are switched off is loaded without them.
TEST(MeshFiles, ShadingNormalsFalseDropsTheFilesNormals) {
  const std::string mesh = write_mesh("mesh_files_off.ply", ply(false));
  const std::string off = mesh.substr(0, mesh.size() - 1) + R"(, "shading_normals": false})";
  const auto scene = build(scene_from_json(scene_with(off)), scratch_dir());
  EXPECT_EQ(build_report(*scene).shading_normal_vertices(), 0u);
  SurfaceHit hit;
  ASSERT_TRUE(scene->intersect({{0.5f, 0.5f, 3}, {0, 0, -1}, kInf}, &hit));
  EXPECT_EQ(hit.ns.z, 1.0f);
}

}  // namespace
}  // namespace snell::test
