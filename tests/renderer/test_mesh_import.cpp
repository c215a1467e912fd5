// Mesh import of untrusted bytes: the formats accepted and refused, an import
// that opens no file but the upload, and the limits that bound what one
// upload can cost a worker (each shown at its size).
#include <sys/inotify.h>
#include <unistd.h>

#include <assimp/Importer.hpp>
#include <assimp/scene.h>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cstring>
#include <filesystem>
#include <fstream>

#include "scene/budget.h"
#include "scene/mesh_io.h"
#include "support.h"

namespace snell::test {
namespace {

namespace fs = std::filesystem;

std::string mesh_file(const std::string& name) { return read_file(source_path("tests/data/meshes/" + name)); }

// The InputError inspect_mesh raises, or a failure when it raises none.
InputError inspect_error(const std::string& bytes, const std::string& name, const MeshLimits& limits = {}) {
  try {
    inspect_mesh(bytes, name, "scene.shapes[0].mesh.file", limits);
  } catch (const InputError& e) {
    EXPECT_EQ(e.field(), "scene.shapes[0].mesh.file") << e.what();
    return e;
  }
  ADD_FAILURE() << name << " was accepted";
  return InputError("", "");
}

bool message_has(const InputError& e, const std::string& part) {
  return std::string(e.message()).find(part) != std::string::npos;
}

// A binary glTF from its JSON and BIN chunk, as tests/data/meshes/make_meshes.py writes them.
std::string glb(const nlohmann::json& doc, std::string bin = "") {
  std::string text = doc.dump();
  text.resize((text.size() + 3) / 4 * 4, ' ');
  bin.resize((bin.size() + 3) / 4 * 4, '\0');
  const auto u32 = [](uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  std::string chunks = u32(uint32_t(text.size())) + u32(0x4E4F534A) + text;
  if (!bin.empty()) chunks += u32(uint32_t(bin.size())) + u32(0x004E4942) + bin;
  return "glTF" + u32(2) + u32(uint32_t(12 + chunks.size())) + chunks;
}

// The triangle of triangle.glb: three float positions and three uint16 indices.
std::string triangle_bin() {
  const float p[9] = {-1, 0, 0, 1, 0, 0, 0, 1.5f, 0};
  const uint16_t i[3] = {0, 1, 2};
  return std::string(reinterpret_cast<const char*>(p), sizeof p) + std::string(reinterpret_cast<const char*>(i), 6);
}

// One triangle. With `external`, its data is in a second buffer: in a .glb the
// first buffer is always the BIN chunk.
nlohmann::json triangle_doc(const nlohmann::json& external = nullptr) {
  nlohmann::json buffers = {{{"byteLength", 42}}};
  if (!external.is_null()) buffers.push_back(external);
  const int data = int(buffers.size()) - 1;
  return {{"asset", {{"version", "2.0"}}},
          {"scene", 0},
          {"scenes", {{{"nodes", {0}}}}},
          {"nodes", {{{"mesh", 0}}}},
          {"meshes", {{{"primitives", {{{"attributes", {{"POSITION", 0}}}, {"indices", 1}}}}}}},
          {"buffers", buffers},
          {"bufferViews",
           {{{"buffer", data}, {"byteOffset", 0}, {"byteLength", 36}},
            {{"buffer", data}, {"byteOffset", 36}, {"byteLength", 6}}}},
          {"accessors",
           {{{"bufferView", 0}, {"componentType", 5126}, {"count", 3}, {"type", "VEC3"}, {"min", {-1, 0, 0}},
             {"max", {1, 1.5, 0}}},
            {{"bufferView", 1}, {"componentType", 5123}, {"count", 3}, {"type", "SCALAR"}}}}};
}

// An OBJ of `faces` faces, each over the same `n` vertices of a circle.
std::string obj_polygons(int n, int faces) {
  std::string s;
  for (int i = 0; i < n; ++i) {
    const double a = 2 * 3.141592653589793 * i / n;
    s += "v " + std::to_string(std::cos(a)) + " " + std::to_string(std::sin(a)) + " 0\n";
  }
  std::string face = "f";
  for (int i = 1; i <= n; ++i) face += " " + std::to_string(i);
  face += "\n";
  for (int f = 0; f < faces; ++f) s += face;
  return s;
}

// ---------------------------------------------------------------------------
// Formats

TEST(MeshFormats, EachAcceptedFormatImports) {
  struct Case {
    std::string file, format;
    uint64_t vertices, triangles;
  };
  for (const Case& c : std::vector<Case>{{"triangle.obj", "obj", 3, 1},
                                         {"quad_and_hexagon.obj", "obj", 10, 6},
                                         {"triangle_ascii.ply", "ply", 3, 1},
                                         {"triangle_binary.ply", "ply", 3, 1},
                                         {"triangle_big_endian.ply", "ply", 3, 1},
                                         {"triangle.glb", "glb", 3, 1},
                                         {"instanced.glb", "glb", 6, 2}}) {
    const MeshInfo info = inspect_mesh(mesh_file(c.file), c.file, "f");
    EXPECT_EQ(info.format, c.format) << c.file;
    EXPECT_EQ(info.vertices, c.vertices) << c.file;
    EXPECT_EQ(info.triangles, c.triangles) << c.file;
    EXPECT_EQ(info.bytes, mesh_file(c.file).size()) << c.file;
  }
  const MeshInfo polygons = inspect_mesh(mesh_file("quad_and_hexagon.obj"), "m.obj", "f");
  EXPECT_EQ(polygons.polygons, 2u);
  EXPECT_EQ(polygons.max_polygon_vertices, 6u);
}

TEST(MeshFormats, ExtensionInAnyCaseOrContentWhenThereIsNone) {
  EXPECT_EQ(inspect_mesh(mesh_file("triangle.glb"), "dir/MODEL.GLB", "f").format, "glb");
  // A blob known only by its sha256 has no extension: its content tells.
  const std::string sha(64, 'a');
  EXPECT_EQ(inspect_mesh(mesh_file("triangle.glb"), sha, "f").format, "glb");
  EXPECT_EQ(inspect_mesh(mesh_file("triangle_binary.ply"), sha, "f").format, "ply");
  EXPECT_EQ(inspect_mesh(mesh_file("triangle.obj"), sha, "f").format, "obj");
}

TEST(MeshFormats, OtherFormatsAreRefusedWithTheField) {
  for (const char* name : {"model.fbx", "model.dae", "model.blend", "model.3ds", "model.stl", "model.x"})
    EXPECT_TRUE(message_has(inspect_error("solid x\n", name), "is not accepted")) << name;
  EXPECT_TRUE(message_has(inspect_error(mesh_file("triangle.obj"), "model.gltf"), "upload a binary glTF (.glb)"));
  EXPECT_TRUE(message_has(inspect_error(mesh_file("triangle.obj"), "model.ply"), "is not a PLY file"));
  EXPECT_TRUE(message_has(inspect_error(mesh_file("triangle.obj"), "model.glb"), "is not a binary glTF file"));
}

// Only the chosen format's importer is registered: content that another
// importer would claim is never handed to it.
TEST(MeshFormats, ContentOfAnotherFormatIsNotSniffedIntoItsImporter) {
  // An ASCII STL named .obj: Assimp's STL importer would read this triangle.
  const std::string stl =
      "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
  const InputError e = inspect_error(stl, "model.obj");
  EXPECT_TRUE(message_has(e, "OBJ")) << e.what();
}

TEST(MeshFormats, EmptyUploadIsAnInputErrorNamingTheField) {
  const InputError e = inspect_error("", "glass_blob.obj");
  EXPECT_EQ(e.field(), "scene.shapes[0].mesh.file");
  EXPECT_TRUE(message_has(e, "is empty")) << e.what();
}

// Assimp leaks the mesh it was building when a face names an element past the
// end (found by fuzz_mesh_obj; tests/fuzz/regressions/fuzz_mesh_obj).
TEST(MeshFormats, ObjIndicesMustNameWhatTheFileDefines) {
  const std::string tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
  EXPECT_TRUE(message_has(inspect_error(tri + "f 1 2 35\n", "m.obj"), "line 4 refers to vertex 35, but the file has 3"));
  EXPECT_TRUE(message_has(inspect_error(tri + "f -4 -3 -2\n", "m.obj"), "vertex -4 before the 3 defined so far"));
  EXPECT_TRUE(message_has(inspect_error(tri + "vn 0 0 1\nf 1//2 2//1 3//1\n", "m.obj"), "normal 2, but the file has 1"));
  EXPECT_TRUE(message_has(inspect_error(tri + "f 1/1 2/1 3/1\n", "m.obj"), "texture coordinate 1, but the file has 0"));
  // Indices may refer forward, and relative ones back.
  EXPECT_EQ(inspect_mesh("f 1 2 3\n" + tri + "f -3 -2 -1\n", "m.obj", "f").triangles, 2u);
}

// Assimp takes the encoding from the second line only, and leaks its mesh when
// a body it misreads throws (found by fuzz_mesh_ply; tests/fuzz/regressions).
TEST(MeshFormats, PlyHeaderIsReadAsAssimpReadsIt) {
  const std::string ply = mesh_file("triangle_binary.ply");
  const std::string after_magic = ply.substr(4);
  EXPECT_TRUE(message_has(inspect_error("ply\ncomment first\n" + after_magic, "t.ply"), "line after 'ply' must be the format"));
  EXPECT_TRUE(message_has(inspect_error("ply\nformat ascii 1.0\n" + after_magic, "t.ply"), "unknown keyword 'format'"));
  EXPECT_TRUE(message_has(
      inspect_error("ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\n"
                    "element vertex 0\nproperty float x\nend_header\n",
                    "t.ply"),
      "faces must come after the vertices"));
}

TEST(MeshFormats, NonFiniteVerticesAreRefused) {
  EXPECT_TRUE(message_has(inspect_error("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "m.obj"), "not finite"));
}

// ---------------------------------------------------------------------------
// Workers render only what they were sent

TEST(MeshFiles, GltfWithAnExternalBufferIsRefusedAtSubmit) {
  const InputError e = inspect_error(mesh_file("external_buffer.glb"), "external_buffer.glb");
  EXPECT_TRUE(message_has(e, "buffers[1].uri refers to a file outside the upload")) << e.what();
  const std::string absolute = glb(triangle_doc({{"byteLength", 42}, {"uri", "/etc/passwd"}}), triangle_bin());
  EXPECT_TRUE(message_has(inspect_error(absolute, "m.glb"), "buffers[1].uri")) << e.what();
  // An embedded data: URI is part of the upload and is accepted.
  const std::string data_uri = glb(
      triangle_doc({{"byteLength", 42},
                    {"uri", "data:application/octet-stream;base64,AACAvwAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAwD8AAAAAAAABAAIA"}}),
      triangle_bin());
  EXPECT_EQ(inspect_mesh(data_uri, "m.glb", "f").triangles, 1u);
}

// Watches a directory for any open of a file in it, through inotify.
class OpenWatch {
 public:
  explicit OpenWatch(const fs::path& dir) : fd_(inotify_init1(IN_NONBLOCK)) {
    EXPECT_GE(fd_, 0) << std::strerror(errno);
    EXPECT_GE(inotify_add_watch(fd_, dir.c_str(), IN_OPEN | IN_ACCESS), 0) << std::strerror(errno);
  }
  ~OpenWatch() { close(fd_); }
  // Names of files opened or read since the last call.
  std::vector<std::string> events() {
    std::vector<std::string> names;
    alignas(inotify_event) char buf[4096];
    for (ssize_t n; (n = read(fd_, buf, sizeof buf)) > 0;)
      for (char* p = buf; p < buf + n;) {
        const auto* e = reinterpret_cast<const inotify_event*>(p);
        names.push_back(e->len ? e->name : "");
        p += sizeof(inotify_event) + e->len;
      }
    return names;
  }

 private:
  int fd_;
};

// A worker given such a file directly (no coordinator check before it) opens
// nothing: the structural check refuses it, and the importer alone, behind
// the IOSystem, is refused every path it asks for. The files it asks for
// exist, and inotify sees whether anything opens them; a plain Assimp import
// of the same bytes (the code before this IOSystem) does open them.
TEST(MeshFiles, AWorkerImportOpensNoFileButTheUpload) {
  const fs::path dir = fs::temp_directory_path() / ("snell-mesh-secret-" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path secret = dir / "secret.bin", mtl = dir / "secret.mtl";
  std::ofstream(secret, std::ios::binary) << triangle_bin();
  std::ofstream(mtl) << "newmtl x\nKd 1 0 0\n";
  const std::string external = glb(triangle_doc({{"byteLength", 42}, {"uri", secret.string()}}), triangle_bin());
  const std::string relative =
      glb(triangle_doc({{"byteLength", 42}, {"uri", "../../../.." + fs::canonical(secret).string()}}), triangle_bin());
  const std::string obj = "mtllib " + mtl.string() + "\nmtllib ../../../.." + fs::canonical(mtl).string() +
                          "\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl x\nf 1 2 3\n";
  OpenWatch watch(dir);
  const MeshLimits limits;

  // The worker's import: the structural check refuses the glTF before Assimp runs.
  for (const std::string& bytes : {external, relative})
    EXPECT_THROW(read_mesh(bytes, "m.glb", "shapes[0].mesh.blob", limits), InputError);
  // The importer by itself: asks for the buffer, is refused, and fails.
  for (const std::string& bytes : {external, relative}) {
    std::vector<std::string> refused;
    try {
      import_mesh(bytes, MeshFormat::kGlb, "shapes[0].mesh.blob", limits, nullptr, nullptr, &refused);
      ADD_FAILURE() << "an import that needs an external buffer succeeded";
    } catch (const InputError& e) {
      EXPECT_EQ(e.field(), "shapes[0].mesh.blob");
      EXPECT_TRUE(message_has(e, "cannot read mesh")) << e.what();
    }
    ASSERT_FALSE(refused.empty());
    EXPECT_NE(refused[0].find("secret.bin"), std::string::npos) << refused[0];
  }
  // An OBJ's materials: asked for, refused, and the triangle still imports.
  std::vector<std::string> refused;
  const MeshData m = import_mesh(obj, MeshFormat::kObj, "f", limits, nullptr, nullptr, &refused);
  EXPECT_EQ(m.indices.size(), 3u);
  // Both mtllib lines were asked for (and the upload's own name with .mtl, by Assimp's habit).
  EXPECT_GE(std::count_if(refused.begin(), refused.end(),
                          [](const std::string& p) { return p.find("secret.mtl") != std::string::npos; }),
            2);
  EXPECT_EQ(watch.events(), std::vector<std::string>{}) << "the import opened a file in " << dir;

  // The control: Assimp's own file system opens both files for the same bytes.
  Assimp::Importer plain;
  const aiScene* scene = plain.ReadFileFromMemory(external.data(), external.size(), 0, "glb");
  ASSERT_NE(scene, nullptr) << plain.GetErrorString();
  EXPECT_EQ(scene->mMeshes[0]->mNumVertices, 3u);
  Assimp::Importer plain_obj;
  ASSERT_NE(plain_obj.ReadFileFromMemory(obj.data(), obj.size(), 0, "obj"), nullptr);
  const auto opened = watch.events();
  EXPECT_NE(std::find(opened.begin(), opened.end(), "secret.bin"), opened.end());
  EXPECT_NE(std::find(opened.begin(), opened.end(), "secret.mtl"), opened.end());
  fs::remove_all(dir);
}

// ---------------------------------------------------------------------------
// Limits, each at its size

TEST(MeshLimits, TheDefaults) {
  const MeshLimits d;
  EXPECT_EQ(d.max_bytes, 268435456u);
  EXPECT_EQ(d.max_vertices, 33554432u);
  EXPECT_EQ(d.max_triangles, 16777216u);
  EXPECT_EQ(d.max_polygon_vertices, 1024u);
  EXPECT_EQ(d.max_triangulation_work, 134217728u);
  EXPECT_EQ(d.max_node_depth, 256u);
}

TEST(MeshLimits, BytesPerMesh) {
  const std::string tri = mesh_file("triangle.obj");
  MeshLimits limits;
  limits.max_bytes = tri.size();
  EXPECT_EQ(inspect_mesh(tri, "t.obj", "f", limits).triangles, 1u);
  limits.max_bytes = tri.size() - 1;
  EXPECT_TRUE(message_has(inspect_error(tri, "t.obj", limits), "over the limit of"));
  // The default, one byte over: refused before any parsing.
  const InputError e = inspect_error(std::string(MeshLimits{}.max_bytes + 1, ' '), "big.obj");
  EXPECT_TRUE(message_has(e, "268435457 bytes, over the limit of 268435456")) << e.what();
}

// The issue's stall: one face with 200k vertices was triangulated in quadratic time.
TEST(MeshLimits, VerticesPerPolygon) {
  EXPECT_EQ(inspect_mesh(obj_polygons(1024, 1), "p.obj", "f").triangles, 1022u);
  EXPECT_TRUE(message_has(inspect_error(obj_polygons(1025, 1), "p.obj"), "1025 vertices, over the limit of 1024"));
  EXPECT_TRUE(message_has(inspect_error(obj_polygons(200000, 1), "p.obj"), "200000 vertices"));
  // PLY lists are checked before Assimp allocates by their length.
  std::string ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                    "element face 1\nproperty list uint int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n";
  EXPECT_TRUE(message_has(inspect_error(ply + "1025 0 1 2\n", "p.ply"), "face 0 has 1025 vertices"));
  EXPECT_TRUE(message_has(inspect_error(ply + "4000000000 0 1 2\n", "p.ply"), "4000000000 vertices"));
}

// Assimp indexes its vertex arrays with a face's indices unchecked, and keeps one
// mesh per element name: an index past the vertices, and a vertex element
// declared twice, each corrupted its heap (fuzz_mesh_ply; the files are in
// tests/fuzz/regressions/fuzz_mesh_ply). Both are refused before it reads them.
TEST(MeshLimits, PlyFacesNameOnlyVerticesThatExist) {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                           "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
                           "0 0 0\n1 0 0\n0 1 0\n";
  EXPECT_EQ(inspect_mesh(head + "3 0 1 2\n", "p.ply", "f").triangles, 1u);
  EXPECT_TRUE(message_has(inspect_error(head + "3 0 1 3\n", "p.ply"), "face 0 names vertex 3 of 3"));
  EXPECT_TRUE(message_has(inspect_error(head + "3 0 -1 2\n", "p.ply"), "face 0 names vertex -1 of 3"));
  std::string binary = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                       "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  binary += std::string(36, '\0') + std::string("\x03", 1);
  for (const int32_t index : {0, 1, 7}) binary += std::string(reinterpret_cast<const char*>(&index), 4);
  EXPECT_TRUE(message_has(inspect_error(binary, "p.ply"), "face 0 names vertex 7 of 3"));
  const std::string twice = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nelement vertex 1\n"
                            "property float y\nend_header\n0\n0\n";
  EXPECT_TRUE(message_has(inspect_error(twice, "p.ply"), "element 'vertex' is declared twice"));
}

// Ear clipping takes n^2 steps per face: 128 faces of 1024 vertices are 2^27.
TEST(MeshLimits, TriangulationWork) {
  EXPECT_EQ(inspect_mesh(obj_polygons(1024, 128), "p.obj", "f").triangles, 128u * 1022u);
  const InputError e = inspect_error(obj_polygons(1024, 129), "p.obj");
  EXPECT_TRUE(message_has(e, "more than 134217728 steps to triangulate")) << e.what();
  // Triangles and quads are split without ear clipping and cost nothing against it.
  MeshLimits limits;
  limits.max_triangulation_work = 0;
  EXPECT_EQ(inspect_mesh(mesh_file("triangle.obj"), "t.obj", "f", limits).triangles, 1u);
  EXPECT_TRUE(message_has(inspect_error(mesh_file("quad_and_hexagon.obj"), "q.obj", limits), "to triangulate"));
}

// A PLY header's counts are checked before Assimp allocates by them: at the
// default limit the file is refused for lacking the data, one over for the count.
TEST(MeshLimits, VerticesAndTrianglesInAPlyHeader) {
  const auto header = [](uint64_t vertices, uint64_t faces) {
    return "ply\nformat binary_little_endian 1.0\nelement vertex " + std::to_string(vertices) +
           "\nproperty float x\nproperty float y\nproperty float z\nelement face " + std::to_string(faces) +
           "\nproperty list uchar int vertex_indices\nend_header\n";
  };
  const MeshLimits d;
  EXPECT_TRUE(message_has(inspect_error(header(d.max_vertices, 1), "m.ply"), "more instances than the file has bytes"));
  EXPECT_TRUE(message_has(inspect_error(header(d.max_vertices + 1, 1), "m.ply"),
                          "33554433 vertices, over the limit of 33554432"));
  EXPECT_TRUE(message_has(inspect_error(header(3, d.max_triangles), "m.ply"), "more instances than the file has bytes"));
  EXPECT_TRUE(message_has(inspect_error(header(3, d.max_triangles + 1), "m.ply"),
                          "16777217 faces, over the limit of 16777216"));
}

// After the import, before triangulation and flattening: node instances count.
TEST(MeshLimits, VerticesAndTrianglesWithInstances) {
  const std::string two = mesh_file("instanced.glb");  // one triangle drawn by two nodes
  MeshLimits limits;
  limits.max_vertices = 6;
  limits.max_triangles = 2;
  EXPECT_EQ(inspect_mesh(two, "i.glb", "f", limits).triangles, 2u);
  limits.max_vertices = 5;
  EXPECT_TRUE(message_has(inspect_error(two, "i.glb", limits), "more than 5 vertices (with node instances)"));
  limits.max_vertices = 6;
  limits.max_triangles = 1;
  EXPECT_TRUE(message_has(inspect_error(two, "i.glb", limits), "more than 1 triangles"));
}

TEST(MeshLimits, GltfNodeDepth) {
  const auto chain = [](int depth) {
    nlohmann::json doc = triangle_doc();
    nlohmann::json nodes = nlohmann::json::array();
    for (int i = 0; i < depth; ++i)
      nodes.push_back(i + 1 < depth ? nlohmann::json{{"children", {i + 1}}} : nlohmann::json{{"mesh", 0}});
    doc["nodes"] = nodes;
    return glb(doc, triangle_bin());
  };
  EXPECT_EQ(inspect_mesh(chain(256), "c.glb", "f").triangles, 1u);
  EXPECT_TRUE(message_has(inspect_error(chain(257), "c.glb"), "deeper than 256 levels"));
  // A cycle never reaches a root; a node with two parents would be copied twice.
  nlohmann::json doc = triangle_doc();
  doc["nodes"] = {{{"children", {1}}}, {{"children", {0}}, {"mesh", 0}}};
  EXPECT_TRUE(message_has(inspect_error(glb(doc, triangle_bin()), "c.glb"), "or in a cycle"));
  doc["nodes"] = {{{"children", {2}}}, {{"children", {2}}}, {{"mesh", 0}}};
  doc["scenes"] = {{{"nodes", {0, 1}}}};
  EXPECT_TRUE(message_has(inspect_error(glb(doc, triangle_bin()), "c.glb"), "more than one parent"));
}

// Assimp parses a glTF's JSON recursively: 64 levels are accepted, 65 not.
TEST(MeshLimits, GltfJsonDepth) {
  const auto nested = [](int levels) {  // the top object is level 1, "extras" adds the rest
    nlohmann::json doc = triangle_doc();
    nlohmann::json v = 1;
    for (int i = 0; i < levels - 1; ++i) v = nlohmann::json::array({v});
    doc["extras"] = v;
    return glb(doc, triangle_bin());
  };
  EXPECT_EQ(inspect_mesh(nested(64), "d.glb", "f").triangles, 1u);
  EXPECT_TRUE(message_has(inspect_error(nested(65), "d.glb"), "nests deeper than 64 levels"));
}

// Each primitive gets its own copy of the data it refers to.
TEST(MeshLimits, GltfPrimitivesSharingOneAccessor) {
  nlohmann::json doc = triangle_doc();
  doc["meshes"][0]["primitives"].push_back(doc["meshes"][0]["primitives"][0]);
  MeshLimits limits;
  limits.max_vertices = 6;
  EXPECT_EQ(inspect_mesh(glb(doc, triangle_bin()), "p.glb", "f", limits).triangles, 2u);
  limits.max_vertices = 5;
  EXPECT_TRUE(message_has(inspect_error(glb(doc, triangle_bin()), "p.glb", limits), "more than 5 vertices in all"));
}

// All the attribute data primitives refer to is bounded at 8 values per vertex
// of the limit: a position, a normal and six more.
TEST(MeshLimits, GltfAttributeValues) {
  const auto with_attributes = [](int n) {
    nlohmann::json doc = triangle_doc();
    auto& attributes = doc["meshes"][0]["primitives"][0]["attributes"];
    for (int i = 1; i < n; ++i) attributes["_EXTRA" + std::to_string(i)] = 0;
    return glb(doc, triangle_bin());
  };
  MeshLimits limits;
  limits.max_vertices = 3;
  EXPECT_EQ(inspect_mesh(with_attributes(8), "a.glb", "f", limits).triangles, 1u);
  EXPECT_TRUE(message_has(inspect_error(with_attributes(9), "a.glb", limits), "more than 24 attribute values"));
}

TEST(MeshLimits, MalformedStructureIsAnInputError) {
  const std::string tri = mesh_file("triangle_binary.ply");
  EXPECT_TRUE(message_has(inspect_error(tri.substr(0, tri.size() - 2), "t.ply"), "runs past the end of the file"));
  const std::string g = mesh_file("triangle.glb");
  EXPECT_TRUE(message_has(inspect_error(g.substr(0, g.size() - 4), "t.glb"), "length differs"));
  std::string v1 = g;
  v1[4] = 1;
  EXPECT_TRUE(message_has(inspect_error(v1, "t.glb"), "version 1 is not 2"));
}

// ---------------------------------------------------------------------------
// Budgets: cancel, time and memory stop a build with BuildAborted, not InputError

std::string triangle_scene(const std::string& file) {
  return R"({"shapes": [{"mesh": {"file": ")" + file + R"("}}, {"sphere": {"radius": 1}}]})";
}

BuildAborted::Reason abort_reason(const v1::Scene& scene, const BuildOptions& options, std::string* field = nullptr) {
  static auto device = make_device();
  try {
    build_scene(device, scene, files_relative_to(source_path("tests/data/meshes")), options);
  } catch (const InputError& e) {
    ADD_FAILURE() << "an InputError, not BuildAborted: " << e.what();
  } catch (const BuildAborted& e) {
    if (field) *field = e.field();
    return e.reason();
  }
  ADD_FAILURE() << "the build was not stopped";
  return BuildAborted::Reason::kCancelled;
}

TEST(BuildBudget, CancelStopsTheBuild) {
  const v1::Scene scene = scene_from_json(triangle_scene("triangle.obj"));
  std::atomic<bool> cancel{true};
  BuildOptions options;
  options.cancel = &cancel;
  std::string field;
  EXPECT_EQ(abort_reason(scene, options, &field), BuildAborted::Reason::kCancelled);
  EXPECT_EQ(field, "shapes[0]");
  cancel = false;
  static auto device = make_device();
  EXPECT_NO_THROW(build_scene(device, scene, files_relative_to(source_path("tests/data/meshes")), options));
}

// Inside Assimp's reading, its progress handler is the only way to stop it:
// import_mesh makes no check of its own before the importer's first report.
TEST(BuildBudget, CancelReachesInsideTheImporter) {
  std::atomic<bool> cancel{true};
  BuildOptions options;
  options.cancel = &cancel;
  const BuildBudget budget(options);
  try {
    import_mesh(obj_polygons(3, 1000), MeshFormat::kObj, "shapes[0].mesh.file", {}, &budget);
    FAIL() << "the import was not stopped";
  } catch (const BuildAborted& e) {
    EXPECT_EQ(e.reason(), BuildAborted::Reason::kCancelled);
    EXPECT_EQ(e.field(), "shapes[0].mesh.file");
  }
}

TEST(BuildBudget, TimeStopsTheBuild) {
  BuildOptions options;
  options.max_seconds = 1e-9;
  EXPECT_EQ(abort_reason(scene_from_json(triangle_scene("triangle.obj")), options), BuildAborted::Reason::kOverTime);
}

TEST(BuildBudget, MemoryStopsTheBuildNamingTheShape) {
  const v1::Scene scene = scene_from_json(triangle_scene("quad_and_hexagon.obj"));
  BuildOptions options;
  options.max_bytes = 64;  // less than the hexagon's vertices
  std::string field;
  EXPECT_EQ(abort_reason(scene, options, &field), BuildAborted::Reason::kOverMemory);
  EXPECT_EQ(field, "shapes[0].mesh");
  options.max_bytes = 64 << 10;
  static auto device = make_device();
  EXPECT_NO_THROW(build_scene(device, scene, files_relative_to(source_path("tests/data/meshes")), options));
}

TEST(BuildBudget, MeshLimitsComeWithTheOptions) {
  BuildOptions options;
  options.mesh_limits.max_triangles = 5;
  static auto device = make_device();
  EXPECT_THROW(build_scene(device, scene_from_json(triangle_scene("quad_and_hexagon.obj")),
                           files_relative_to(source_path("tests/data/meshes")), options),
               InputError);
}

// The memory budget counts the BVH before it is built at 256 bytes per
// primitive, which bounds what Embree reports for a large mesh.
TEST(BuildBudget, BvhEstimateBoundsTheBvh) {
  const int n = 40000;
  std::string obj;
  for (int i = 0; i < n; ++i) {
    const float x = float(i % 200), y = float(i / 200);
    obj += "v " + std::to_string(x) + " " + std::to_string(y) + " 0\nv " + std::to_string(x + 1) + " " +
           std::to_string(y) + " 0\nv " + std::to_string(x) + " " + std::to_string(y + 1) + " 0\n";
    obj += "f " + std::to_string(3 * i + 1) + " " + std::to_string(3 * i + 2) + " " + std::to_string(3 * i + 3) + "\n";
  }
  const fs::path dir = fs::temp_directory_path() / ("snell-bvh-" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "grid.obj") << obj;
  static auto device = make_device();
  const auto built = build_scene(device, scene_from_json(R"({"shapes": [{"mesh": {"file": "grid.obj"}}]})"),
                                 files_relative_to(dir.string()));
  const v1::BuildReport& r = build_report(*built);
  EXPECT_EQ(r.triangles(), uint64_t(n));
  EXPECT_GT(r.bvh_bytes(), 0u);
  EXPECT_LE(r.bvh_bytes(), 256u * r.triangles()) << r.bvh_bytes() / double(r.triangles()) << " bytes per triangle";
  fs::remove_all(dir);
}

}  // namespace
}  // namespace snell::test
