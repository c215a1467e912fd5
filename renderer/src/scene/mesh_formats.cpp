#include "scene/mesh_formats.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <optional>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "snell/error.h"

namespace snell {
namespace {

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The extension of the last path component, lowercase and without the dot.
std::string extension_of(const std::string& name) {
  const size_t slash = name.find_last_of("/\\");
  const std::string base = slash == std::string::npos ? name : name.substr(slash + 1);
  const size_t dot = base.rfind('.');
  return dot == std::string::npos ? "" : lower(base.substr(dot + 1));
}

bool starts_with(const std::string& bytes, std::string_view prefix) {
  return bytes.size() >= prefix.size() && std::string_view(bytes).substr(0, prefix.size()) == prefix;
}
bool looks_like_ply(const std::string& b) { return starts_with(b, "ply\n") || starts_with(b, "ply\r\n"); }
bool looks_like_glb(const std::string& b) { return starts_with(b, "glTF"); }

// ---------------------------------------------------------------------------
// PLY: the header declares every element's count and properties; Assimp
// allocates by those counts and by each list's own length before it reads the
// data, so both are checked against the limits and against the bytes present.

struct PlyProperty {
  bool list = false;
  int count_size = 0;  // bytes of a list's length
  bool count_signed = false;
  int size = 0;        // bytes of a value (of each list item)
  bool integer = true;
};

struct PlyElement {
  std::string name;
  uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

enum class PlyEncoding { kAscii, kLittle, kBig };

struct PlyType {
  int size;
  bool integer, is_signed;
};

std::optional<PlyType> ply_type(const std::string& t) {
  if (t == "char" || t == "int8") return PlyType{1, true, true};
  if (t == "uchar" || t == "uint8") return PlyType{1, true, false};
  if (t == "short" || t == "int16") return PlyType{2, true, true};
  if (t == "ushort" || t == "uint16") return PlyType{2, true, false};
  if (t == "int" || t == "int32") return PlyType{4, true, true};
  if (t == "uint" || t == "uint32") return PlyType{4, true, false};
  if (t == "float" || t == "float32") return PlyType{4, false, true};
  if (t == "double" || t == "float64" || t == "double64") return PlyType{8, false, true};
  return std::nullopt;
}

std::vector<std::string_view> split_words(std::string_view line) {
  std::vector<std::string_view> words;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
    const size_t start = i;
    while (i < line.size() && line[i] != ' ' && line[i] != '\t' && line[i] != '\r') ++i;
    if (i > start) words.push_back(line.substr(start, i - start));
  }
  return words;
}

std::optional<uint64_t> parse_count(std::string_view s) {
  if (s.empty() || s.size() > 19) return std::nullopt;
  uint64_t v = 0;
  for (char c : s) {
    if (c < '0' || c > '9') return std::nullopt;
    v = v * 10 + uint64_t(c - '0');
  }
  return v;
}

class PlyCheck {
 public:
  PlyCheck(const std::string& bytes, const std::string& field, const MeshLimits& limits)
      : bytes_(bytes), field_(field), limits_(limits) {}

  void run() {
    read_header();
    check_counts();
    if (encoding_ == PlyEncoding::kAscii) check_ascii_body();
    else check_binary_body();
  }

 private:
  bool version_ok_ = false;
  [[noreturn]] void fail(const std::string& message) const { throw InputError(field_, "PLY " + message); }

  // The next line of the header, without its end.
  std::optional<std::string_view> next_line() {
    if (pos_ >= bytes_.size()) return std::nullopt;
    const size_t end = bytes_.find('\n', pos_);
    const size_t stop = end == std::string::npos ? bytes_.size() : end;
    std::string_view line(bytes_.data() + pos_, stop - pos_);
    pos_ = end == std::string::npos ? bytes_.size() : end + 1;
    return line;
  }

  // Assimp takes the encoding from the line after "ply" and from nowhere else,
  // so that is where the format line must be, once.
  void read_header() {
    next_line();  // "ply", checked by mesh_format
    const auto format = next_line();
    if (!format || split_words(*format).empty() || split_words(*format)[0] != "format")
      fail("header: the line after 'ply' must be the format line");
    read_format(split_words(*format));
    for (int n = 3;; ++n) {
      const auto line = next_line();
      if (!line) fail("header has no end_header line");
      const auto w = split_words(*line);
      if (w.empty()) continue;
      const std::string_view key = w[0];
      if (key == "end_header") break;
      if (key == "comment" || key == "obj_info") continue;
      if (key == "element") read_element(w);
      else if (key == "property") read_property(w);
      else fail("header line " + std::to_string(n) + ": unknown keyword '" + std::string(key) + "'");
    }
    // PLY has one version, 1.0. Assimp ignores the word, and a header whose version
    // was a run of NUL bytes sent its binary reader into a loop (fuzz_mesh_ply,
    // tests/fuzz/regressions/fuzz_mesh_ply/version_of_nul_bytes.ply). Checked once
    // the header is read, so that its other faults are named first.
    if (!version_ok_) fail("header: format version must be 1.0");
  }

  void read_format(const std::vector<std::string_view>& w) {
    if (w.size() != 3) fail("header: format needs an encoding and a version");
    if (w[1] == "ascii") encoding_ = PlyEncoding::kAscii;
    else if (w[1] == "binary_little_endian") encoding_ = PlyEncoding::kLittle;
    else if (w[1] == "binary_big_endian") encoding_ = PlyEncoding::kBig;
    else fail("header: unknown format '" + std::string(w[1]) + "'");
    version_ok_ = w[2] == "1.0" || w[2] == "1";
  }

  void read_element(const std::vector<std::string_view>& w) {
    if (w.size() != 3) fail("header: element needs a name and a count");
    // Assimp reads the count of any other element from its name ("element 1e9x 3" holds 1e9).
    if (!(w[1] == "vertex" || w[1] == "face" || w[1] == "tristrips" || w[1] == "edge" || w[1] == "material"))
      fail("header: element '" + std::string(w[1]) + "' is not one of vertex, face, tristrips, edge, material");
    const auto count = parse_count(w[2]);
    if (!count) fail("header: element '" + std::string(w[1]) + "' has no valid count");
    // Assimp keeps one mesh per element name: a second declaration corrupted its
    // heap (fuzz_mesh_ply, tests/data/bad_scenes/assimp_double_free.ply).
    if (std::any_of(elements_.begin(), elements_.end(), [&](const PlyElement& e) { return e.name == w[1]; }))
      fail("header: element '" + std::string(w[1]) + "' is declared twice");
    // Assimp builds faces onto the mesh its vertices made.
    if (w[1] == "face" && std::none_of(elements_.begin(), elements_.end(), [](const PlyElement& e) {
          return e.name == "vertex";
        }))
      fail("header: faces must come after the vertices");
    elements_.push_back({std::string(w[1]), *count, {}});
  }

  void read_property(const std::vector<std::string_view>& w) {
    if (elements_.empty()) fail("header: a property before any element");
    PlyProperty p;
    if (w.size() == 5 && w[1] == "list") {
      const auto count = ply_type(std::string(w[2])), item = ply_type(std::string(w[3]));
      if (!count || !item || !count->integer) fail("header: bad list property '" + std::string(w[4]) + "'");
      p = {true, count->size, count->is_signed, item->size, item->integer};
    } else if (w.size() == 3) {
      const auto t = ply_type(std::string(w[1]));
      if (!t) fail("header: unknown property type '" + std::string(w[1]) + "'");
      p.size = t->size;
      p.integer = t->integer;
    } else {
      fail("header: malformed property line");
    }
    elements_.back().properties.push_back(p);
  }

  // The least an instance of the element takes in the body: the counts must fit in the file.
  uint64_t min_instance_bytes(const PlyElement& e) const {
    uint64_t n = 0;
    for (const auto& p : e.properties)
      n += encoding_ == PlyEncoding::kAscii ? 2 : uint64_t(p.list ? p.count_size : p.size);
    return std::max<uint64_t>(n, 1);
  }

  void check_counts() const {
    for (const auto& e : elements_) {
      if (e.name == "vertex" && e.count > limits_.max_vertices)
        fail("has " + std::to_string(e.count) + " vertices, over the limit of " + std::to_string(limits_.max_vertices));
      if (e.name == "face" && e.count > limits_.max_triangles)
        fail("has " + std::to_string(e.count) + " faces, over the limit of " + std::to_string(limits_.max_triangles) +
             " triangles");
    }
    const uint64_t body = bytes_.size() - pos_;
    uint64_t need = 0;
    for (const auto& e : elements_) {
      if (e.count > body) fail("element '" + e.name + "' declares more instances than the file has bytes");
      need += e.count * min_instance_bytes(e);
      if (need > body) fail("declares more data than the file holds");
    }
  }

  // A list may have at most max_polygon_vertices items in a face, and no more
  // than the file holds anywhere.
  void check_list_length(const PlyElement& e, uint64_t instance, int64_t n, uint64_t available) const {
    if (n < 0) fail("element '" + e.name + "' instance " + std::to_string(instance) + ": negative list length");
    if (e.name == "face" && uint64_t(n) > limits_.max_polygon_vertices)
      fail("face " + std::to_string(instance) + " has " + std::to_string(n) + " vertices, over the limit of " +
           std::to_string(limits_.max_polygon_vertices) + " per polygon");
    if (uint64_t(n) > available)
      fail("element '" + e.name + "' instance " + std::to_string(instance) + ": list runs past the end of the file");
  }

  // Every vertex a face names exists: Assimp indexes its vertex arrays with these
  // unchecked, so an index past them overran its heap (fuzz_mesh_ply).
  void check_index(uint64_t face, int64_t index) const {
    const auto vertex = std::find_if(elements_.begin(), elements_.end(), [](const PlyElement& e) { return e.name == "vertex"; });
    const uint64_t vertices = vertex == elements_.end() ? 0 : vertex->count;
    if (index < 0 || uint64_t(index) >= vertices)
      fail("face " + std::to_string(face) + " names vertex " + std::to_string(index) + " of " + std::to_string(vertices));
  }

  int64_t read_binary_integer(size_t at, int size, bool is_signed) const {
    uint64_t v = 0;
    for (int i = 0; i < size; ++i) {
      const uint8_t byte = uint8_t(bytes_[at + (encoding_ == PlyEncoding::kBig ? i : size - 1 - i)]);
      v = (v << 8) | byte;
    }
    if (is_signed && size < 8 && (v >> (8 * size - 1)) & 1) return int64_t(v) - (int64_t(1) << (8 * size));
    return int64_t(v);
  }

  void check_binary_body() {
    size_t at = pos_;
    const auto need = [&](uint64_t n, const PlyElement& e) {
      if (n > bytes_.size() - at) fail("element '" + e.name + "' runs past the end of the file");
    };
    for (const auto& e : elements_)
      for (uint64_t i = 0; i < e.count; ++i)
        for (const auto& p : e.properties) {
          if (!p.list) {
            need(uint64_t(p.size), e);
            at += size_t(p.size);
            continue;
          }
          need(uint64_t(p.count_size), e);
          const int64_t n = read_binary_integer(at, p.count_size, p.count_signed);
          at += size_t(p.count_size);
          check_list_length(e, i, n, (bytes_.size() - at) / uint64_t(p.size));
          if (e.name == "face")
            for (int64_t j = 0; j < n; ++j)
              check_index(i, p.integer ? read_binary_integer(at + size_t(j) * size_t(p.size), p.size, true) : -1);
          at += size_t(n) * size_t(p.size);
        }
  }

  // Assimp reads one line per instance in ASCII PLY and parses each value from
  // where the last one stopped, so every line must hold exactly the values its
  // element declares, each a plain number of its type.
  void check_ascii_body() {
    for (const auto& e : elements_)
      for (uint64_t i = 0; i < e.count; ++i) {
        const auto line = next_line();
        if (!line) fail("element '" + e.name + "' has fewer lines than its count");
        const auto w = split_words(*line);
        size_t k = 0;
        const auto value = [&](bool integer) {
          if (k >= w.size()) fail("element '" + e.name + "' instance " + std::to_string(i) + " has too few values");
          if (!is_number(w[k], integer))
            fail("element '" + e.name + "' instance " + std::to_string(i) + ": '" + std::string(w[k]) +
                 "' is not a number of its property's type");
          return w[k++];
        };
        for (const auto& p : e.properties) {
          if (!p.list) {
            value(p.integer);
            continue;
          }
          const std::string_view count = value(true);
          const bool negative = count[0] == '-';
          const auto n = parse_count(negative || count[0] == '+' ? count.substr(1) : count);
          if (!n) fail("element '" + e.name + "' instance " + std::to_string(i) + ": bad list length");
          check_list_length(e, i, negative && *n ? -1 : int64_t(std::min<uint64_t>(*n, INT64_MAX)), w.size() - k);
          for (uint64_t j = 0; j < *n; ++j) {
            const std::string_view index = value(p.integer);
            if (e.name == "face") check_index(i, p.integer ? std::strtoll(std::string(index).c_str(), nullptr, 10) : -1);
          }
        }
        if (k != w.size()) fail("element '" + e.name + "' instance " + std::to_string(i) + " has too many values");
      }
    // Only blank lines may follow.
    while (const auto line = next_line())
      if (!split_words(*line).empty()) fail("has more lines than its elements declare");
  }

  static bool is_number(std::string_view s, bool integer) {
    size_t i = 0;
    if (i < s.size() && (s[i] == '-' || s[i] == '+')) ++i;
    const size_t digits = i;
    while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
    bool any = i > digits;
    if (integer) return any && i == s.size();
    if (i < s.size() && s[i] == '.') {
      const size_t frac = ++i;
      while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
      any = any || i > frac;
    }
    if (!any) return false;
    if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
      ++i;
      if (i < s.size() && (s[i] == '-' || s[i] == '+')) ++i;
      const size_t exp = i;
      while (i < s.size() && std::isdigit(static_cast<unsigned char>(s[i]))) ++i;
      if (i == exp) return false;
    }
    return i == s.size();
  }

  const std::string& bytes_;
  const std::string& field_;
  const MeshLimits& limits_;
  size_t pos_ = 0;
  PlyEncoding encoding_ = PlyEncoding::kAscii;
  std::vector<PlyElement> elements_;
};

// ---------------------------------------------------------------------------
// OBJ: Assimp resolves a face's indices only after reading the whole file, and
// an index out of range then throws out of a half-built mesh, which it leaks.
// So every index of a face, line or point must name a vertex, texture
// coordinate or normal the file defines, counted as Assimp counts them.

class ObjCheck {
 public:
  ObjCheck(const std::string& bytes, const std::string& field) : bytes_(bytes), field_(field) {}

  void run() {
    size_t pos = 0;
    for (uint64_t line = 1; pos < bytes_.size(); ++line) {
      const size_t end = std::min(bytes_.find('\n', pos), bytes_.size());
      read_line(std::string_view(bytes_).substr(pos, end - pos), line);
      pos = end + 1;
    }
    for (int k = 0; k < 3; ++k)
      if (max_[k].index > count_[k])
        fail(max_[k].line, "refers to " + std::string(kKinds[k]) + " " + std::to_string(max_[k].index) +
                               ", but the file has " + std::to_string(count_[k]));
  }

 private:
  static constexpr const char* kKinds[3] = {"vertex", "texture coordinate", "normal"};
  struct Max {
    uint64_t index = 0, line = 0;
  };

  [[noreturn]] void fail(uint64_t line, const std::string& message) const {
    throw InputError(field_, "cannot read mesh: OBJ line " + std::to_string(line) + " " + message);
  }

  void read_line(std::string_view text, uint64_t line) {
    if (text.empty()) return;
    const auto words = split_words(text.substr(1));
    switch (text[0]) {
      case 'v':
        if (text.size() > 1 && (text[1] == ' ' || text[1] == '\t')) {
          // A vertex has 3, 4 (homogeneous) or 6 (with a colour) numbers; Assimp skips others.
          if (words.size() == 3 || words.size() == 4 || words.size() == 6) ++count_[0];
        } else if (text.size() > 1 && text[1] == 't') {
          ++count_[1];
        } else if (text.size() > 1 && text[1] == 'n') {
          ++count_[2];
        }
        return;
      case 'f':
      case 'l':
      case 'p':
        for (const auto& word : words) read_indices(word, line);
        return;
      default: return;
    }
  }

  // "v", "v/t", "v//n" or "v/t/n", each an integer as atoi reads it.
  void read_indices(std::string_view word, uint64_t line) {
    for (int k = 0; k < 3 && !word.empty(); ++k) {
      const size_t slash = word.find('/');
      const std::string_view part = word.substr(0, slash);
      word = slash == std::string_view::npos ? std::string_view() : word.substr(slash + 1);
      const bool negative = !part.empty() && part[0] == '-';
      uint64_t v = 0;
      for (size_t i = negative || (!part.empty() && part[0] == '+'); i < part.size() && std::isdigit(uint8_t(part[i])); ++i)
        v = std::min<uint64_t>(v * 10 + uint64_t(part[i] - '0'), uint64_t(1) << 40);
      if (v == 0) continue;  // empty, or 0, which Assimp refuses without leaking
      if (negative && v > count_[k])
        fail(line, "refers to " + std::string(kKinds[k]) + " -" + std::to_string(v) + " before the " +
                       std::to_string(count_[k]) + " defined so far");
      if (!negative && v > max_[k].index) max_[k] = {v, line};
    }
  }

  const std::string& bytes_;
  const std::string& field_;
  uint64_t count_[3] = {0, 0, 0};
  Max max_[3];
};

// ---------------------------------------------------------------------------
// Binary glTF: a 12-byte header, a JSON chunk and an optional BIN chunk.
// Assimp parses the JSON with a recursive parser and builds the node
// hierarchy recursively, opens every buffer URI through its IOSystem, and
// copies each primitive's data, so those are checked first.

constexpr uint32_t kGlbJson = 0x4E4F534A, kGlbBin = 0x004E4942;

uint32_t le32(const std::string& b, size_t at) {
  return uint32_t(uint8_t(b[at])) | uint32_t(uint8_t(b[at + 1])) << 8 | uint32_t(uint8_t(b[at + 2])) << 16 |
         uint32_t(uint8_t(b[at + 3])) << 24;
}

class GlbCheck {
 public:
  GlbCheck(const std::string& bytes, const std::string& field, const MeshLimits& limits)
      : bytes_(bytes), field_(field), limits_(limits) {}

  void run() {
    const std::string_view json = json_chunk();
    parse(json);
    check_buffers();
    check_nodes();
    check_primitives();
  }

 private:
  [[noreturn]] void fail(const std::string& message) const { throw InputError(field_, "glTF " + message); }

  std::string_view json_chunk() const {
    if (bytes_.size() < 20) fail("file is shorter than its header");
    if (le32(bytes_, 4) != 2) fail("version " + std::to_string(le32(bytes_, 4)) + " is not 2");
    if (le32(bytes_, 8) != bytes_.size()) fail("header's length differs from the file's");
    const uint64_t json_length = le32(bytes_, 12);
    if (le32(bytes_, 16) != kGlbJson) fail("first chunk is not JSON");
    if (json_length > bytes_.size() - 20) fail("JSON chunk runs past the end of the file");
    const size_t bin = 20 + size_t(json_length);
    if (bin + 8 <= bytes_.size()) {
      if (le32(bytes_, bin + 4) != kGlbBin) fail("second chunk is not BIN");
      if (le32(bytes_, bin) > bytes_.size() - bin - 8) fail("BIN chunk runs past the end of the file");
    }
    return std::string_view(bytes_).substr(20, size_t(json_length));
  }

  void parse(std::string_view json) {
    // nlohmann's parser is iterative; the depth bound protects Assimp's recursive one.
    const auto bounded = [](int depth, nlohmann::json::parse_event_t, nlohmann::json&) {
      if (depth > kMaxDepth) throw std::length_error("deep");
      return true;
    };
    try {
      doc_ = nlohmann::json::parse(json.begin(), json.end(), bounded);
    } catch (const std::length_error&) {
      fail("JSON nests deeper than " + std::to_string(kMaxDepth) + " levels");
    } catch (const nlohmann::json::exception& e) {
      fail(std::string("JSON: ") + e.what());
    }
    if (!doc_.is_object()) fail("JSON is not an object");
  }

  const nlohmann::json& array(const char* name) const {
    static const nlohmann::json empty = nlohmann::json::array();
    const auto it = doc_.find(name);
    if (it == doc_.end()) return empty;
    if (!it->is_array()) fail(std::string(name) + " is not an array");
    return *it;
  }

  // An index into the top-level array `into`, as Assimp would follow it.
  uint64_t index(const nlohmann::json& v, const char* into, const std::string& at) const {
    if (!v.is_number_unsigned() || v.get<uint64_t>() >= array(into).size())
      fail(at + " is not an index into " + into);
    return v.get<uint64_t>();
  }

  void check_buffers() const {
    const auto& buffers = array("buffers");
    for (size_t i = 0; i < buffers.size(); ++i) {
      const auto& b = buffers[i];
      if (!b.is_object()) fail("buffers[" + std::to_string(i) + "] is not an object");
      const auto uri = b.find("uri");
      if (uri == b.end()) continue;  // the BIN chunk
      if (!uri->is_string() || uri->get<std::string>().rfind("data:", 0) != 0)
        fail("buffers[" + std::to_string(i) + "].uri refers to a file outside the upload, which a worker never "
             "reads; embed the buffer (a .glb keeps it in its BIN chunk)");
    }
  }

  // Nodes must form trees (the glTF rule) no deeper than the limit: Assimp
  // copies a node once per parent and recurses over children.
  void check_nodes() const {
    const auto& nodes = array("nodes");
    std::vector<int64_t> parent(nodes.size(), -1);
    for (size_t i = 0; i < nodes.size(); ++i) {
      const std::string at = "nodes[" + std::to_string(i) + "]";
      if (!nodes[i].is_object()) fail(at + " is not an object");
      const auto children = nodes[i].find("children");
      if (children == nodes[i].end()) continue;
      if (!children->is_array()) fail(at + ".children is not an array");
      for (size_t k = 0; k < children->size(); ++k) {
        const uint64_t c = index((*children)[k], "nodes", at + ".children[" + std::to_string(k) + "]");
        if (parent[c] != -1 || c == i) fail("nodes[" + std::to_string(c) + "] has more than one parent");
        parent[c] = int64_t(i);
      }
    }
    // Depth of each node by walking up; a cycle never reaches a root.
    for (size_t i = 0; i < nodes.size(); ++i) {
      uint64_t depth = 0;
      for (int64_t n = int64_t(i); n != -1; n = parent[size_t(n)])
        if (++depth > limits_.max_node_depth)
          fail("nodes[" + std::to_string(i) + "] is deeper than " + std::to_string(limits_.max_node_depth) +
               " levels, or in a cycle");
    }
    const auto& scenes = array("scenes");
    for (size_t s = 0; s < scenes.size(); ++s) {
      const auto roots = scenes[s].is_object() ? scenes[s].find("nodes") : scenes[s].end();
      if (!scenes[s].is_object() || roots == scenes[s].end()) continue;
      if (!roots->is_array()) fail("scenes[" + std::to_string(s) + "].nodes is not an array");
      for (size_t k = 0; k < roots->size(); ++k) {
        const std::string at = "scenes[" + std::to_string(s) + "].nodes[" + std::to_string(k) + "]";
        if (parent[index((*roots)[k], "nodes", at)] != -1) fail(at + " is not a root node");
      }
    }
  }

  uint64_t accessor_count(const nlohmann::json& ref, const std::string& at) const {
    const auto& a = array("accessors")[index(ref, "accessors", at)];
    if (!a.is_object()) fail(at + " refers to an accessor that is not an object");
    if (a.contains("sparse")) fail(at + " refers to a sparse accessor, which is not accepted");
    const auto count = a.find("count");
    if (count == a.end() || !count->is_number_unsigned()) fail(at + " refers to an accessor without a count");
    return count->get<uint64_t>();
  }

  // Assimp copies the data of every primitive, so many primitives sharing
  // one large accessor would cost many times the file: bound what they refer to.
  void check_primitives() const {
    const auto& meshes = array("meshes");
    uint64_t positions = 0, indices = 0, values = 0;
    const uint64_t max_values = 8 * limits_.max_vertices;
    for (size_t m = 0; m < meshes.size(); ++m) {
      const auto prims = meshes[m].is_object() ? meshes[m].find("primitives") : meshes[m].end();
      if (!meshes[m].is_object() || prims == meshes[m].end() || !prims->is_array())
        fail("meshes[" + std::to_string(m) + "] has no primitives array");
      for (size_t p = 0; p < prims->size(); ++p) {
        const auto& prim = (*prims)[p];
        const std::string at = "meshes[" + std::to_string(m) + "].primitives[" + std::to_string(p) + "]";
        if (!prim.is_object()) fail(at + " is not an object");
        const auto attributes = prim.find("attributes");
        if (attributes == prim.end() || !attributes->is_object()) fail(at + ".attributes is not an object");
        for (const auto& [name, ref] : attributes->items()) {
          const uint64_t n = accessor_count(ref, at + ".attributes." + name);
          values += n;
          if (name == "POSITION") positions += n;
        }
        if (const auto targets = prim.find("targets"); targets != prim.end() && targets->is_array())
          for (const auto& target : *targets)
            if (target.is_object())
              for (const auto& [name, ref] : target.items()) values += accessor_count(ref, at + ".targets");
        if (const auto ind = prim.find("indices"); ind != prim.end()) indices += accessor_count(*ind, at + ".indices");
        if (positions > limits_.max_vertices)
          fail("primitives have more than " + std::to_string(limits_.max_vertices) + " vertices in all");
        if (indices > 3 * limits_.max_triangles)
          fail("primitives have more than " + std::to_string(limits_.max_triangles) + " triangles in all");
        if (values > max_values)
          fail("primitives refer to more than " + std::to_string(max_values) + " attribute values in all");
      }
    }
  }

  // A glTF nests about 8 deep (extensions of materials); this leaves room.
  static constexpr int kMaxDepth = 64;

  const std::string& bytes_;
  const std::string& field_;
  const MeshLimits& limits_;
  nlohmann::json doc_;
};

}  // namespace

const char* format_name(MeshFormat format) {
  switch (format) {
    case MeshFormat::kObj: return "obj";
    case MeshFormat::kPly: return "ply";
    case MeshFormat::kGlb: return "glb";
  }
  return "";
}

MeshFormat mesh_format(const std::string& bytes, const std::string& name, const std::string& field) {
  const std::string ext = extension_of(name);
  if (ext.empty()) {
    if (looks_like_glb(bytes)) return MeshFormat::kGlb;
    if (looks_like_ply(bytes)) return MeshFormat::kPly;
    return MeshFormat::kObj;
  }
  if (ext == "obj") return MeshFormat::kObj;
  if (ext == "ply") {
    if (!looks_like_ply(bytes)) throw InputError(field, "'" + name + "' is not a PLY file (it does not begin with 'ply')");
    return MeshFormat::kPly;
  }
  if (ext == "glb") {
    if (!looks_like_glb(bytes)) throw InputError(field, "'" + name + "' is not a binary glTF file (no 'glTF' header)");
    return MeshFormat::kGlb;
  }
  if (ext == "gltf")
    throw InputError(field, "'" + name + "': a .gltf file keeps its buffers in other files, which a worker never "
                            "reads; upload a binary glTF (.glb) with its buffers embedded");
  throw InputError(field, "'" + name + "': mesh format '." + ext +
                              "' is not accepted; upload OBJ (.obj), PLY (.ply) or binary glTF (.glb)");
}

void check_mesh_structure(const std::string& bytes, MeshFormat format, const std::string& field,
                          const MeshLimits& limits) {
  switch (format) {
    case MeshFormat::kObj: ObjCheck(bytes, field).run(); return;
    case MeshFormat::kPly: PlyCheck(bytes, field, limits).run(); return;
    case MeshFormat::kGlb: GlbCheck(bytes, field, limits).run(); return;
  }
}

}  // namespace snell
