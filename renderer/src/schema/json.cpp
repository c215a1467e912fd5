// The strict JSON parser: a structural pass of our own (depth, numbers,
// duplicate keys, encoding) with the field path of every error, then
// protobuf's JSON mapping with its errors turned into InputError.
#include "schema/json.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <regex>
#include <set>
#include <unordered_set>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>
#include <nlohmann/json.hpp>

#include "scene.pb.h"
#include "schema/rules.h"
#include "snell/error.h"

namespace snell {
namespace {

using google::protobuf::Descriptor;
using google::protobuf::FieldDescriptor;

// The JSON mapping puts an array directly inside an array only for the
// well-known Value and ListValue types.
bool may_nest_arrays(const Descriptor& type, std::set<const Descriptor*>& seen) {
  if (!seen.insert(&type).second) return false;
  if (type.full_name() == "google.protobuf.Value" || type.full_name() == "google.protobuf.ListValue") return true;
  for (int i = 0; i < type.field_count(); ++i)
    if (const Descriptor* sub = type.field(i)->message_type(); sub && may_nest_arrays(*sub, seen)) return true;
  return false;
}

// Where the parser is: one frame per open object or array.
struct Frame {
  bool array = false;
  size_t elements = 0;  // values seen so far in an array
  std::string key;      // the current key of an object
  bool awaiting_key = true;  // an object between values, where the next token is a key
  std::unordered_set<std::string> keys;
  // When the message type is known: an object's type, and the field its current key
  // names (of an array: the repeated field it is the value of).
  const Descriptor* type = nullptr;
  const FieldDescriptor* field = nullptr;
};

const FieldDescriptor* field_named(const Descriptor& type, const std::string& name) {
  if (const FieldDescriptor* f = type.FindFieldByName(name)) return f;
  for (int i = 0; i < type.field_count(); ++i)
    if (type.field(i)->json_name() == name) return type.field(i);
  return nullptr;
}

// SAX handler that checks the structure and throws InputError naming the path.
class StructureCheck final : public nlohmann::json_sax<nlohmann::json> {
 public:
  // Paths start at `prefix`; errors of the text as a whole name `document` (the prefix by default).
  StructureCheck(std::string_view text, std::string prefix, bool nested_arrays)
      : StructureCheck(text, prefix, nested_arrays, prefix) {}
  // `outer_levels`: how far below the root the documents the depth bound is for sit
  // (a scene inside a request body: 1), so that a scene is refused at the same depth.
  StructureCheck(std::string_view text, std::string prefix, bool nested_arrays, std::string document,
                 int outer_levels = 0)
      : text_(text),
        prefix_(std::move(prefix)),
        document_(std::move(document)),
        nested_arrays_(nested_arrays),
        outer_levels_(outer_levels) {}

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override {
    // protobuf's JSON parser reads any string as a bool ("yes" as true): only true and false are.
    if (const FieldDescriptor* f = current_field(); f && f->cpp_type() == FieldDescriptor::CPPTYPE_BOOL)
      fail(pending_path(), "must be true or false");
    return value();
  }
  bool binary(binary_t&) override { return value(); }

  bool start_object(std::size_t) override { return open(false); }
  bool key(string_t& k) override {
    Frame& f = frames_.back();
    f.key = k;
    f.awaiting_key = false;
    f.field = f.type ? field_named(*f.type, k) : nullptr;
    if (!f.keys.insert(k).second) fail(path(), "duplicate key");
    return true;
  }
  bool end_object() override { return close(); }
  bool start_array(std::size_t) override {
    const bool in_array = !frames_.empty() && frames_.back().array;
    open(true);
    if (in_array && !nested_arrays_) fail(path_of(frames_.size() - 1), "an array cannot hold an array here");
    return true;
  }
  bool end_array() override { return close(); }

  bool parse_error(std::size_t position, const std::string&, const nlohmann::detail::exception& error) override {
    const bool in_value = !frames_.empty() && (frames_.back().array || !frames_.back().awaiting_key);
    if (in_value) {
      // NaN and Infinity are not JSON, but they are values a user meant for a field.
      if (const std::string literal = non_finite_literal(position); !literal.empty())
        fail(pending_path(), "must be finite (" + literal + " is not a JSON number)");
      // nlohmann reports a number that overflows a double as out_of_range.406.
      if (error.id == 406) fail(pending_path(), "must be finite (" + number_at(position) + " overflows a double)");
      // A bad string (invalid UTF-8, a lone surrogate) belongs to the field it is the value of.
      const std::string why = reason(error);
      if (const size_t at = why.find("invalid string: "); at != std::string::npos) fail(pending_path(), why.substr(at));
    }
    // A bad string as a key belongs to the object that holds it.
    if (const std::string why = reason(error); !frames_.empty() && why.find("invalid string: ") != std::string::npos)
      fail(path_of(frames_.size() - 1), "a key is an " + why.substr(why.find("invalid string: ")));
    fail(document_, "malformed JSON at " + where(position) + ": " + reason(error));
  }

 private:
  bool value() {
    if (frames_.empty()) return true;
    Frame& f = frames_.back();
    if (f.array) ++f.elements;
    else f.awaiting_key = true;
    return true;
  }
  bool open(bool array) {
    const FieldDescriptor* parent = current_field();
    value();
    if (int(frames_.size()) >= kMaxJsonDepth + outer_levels_)
      fail(path(), "nested deeper than " + std::to_string(kMaxJsonDepth) + " levels of objects and arrays");
    const bool root = frames_.empty();
    frames_.emplace_back();
    Frame& f = frames_.back();
    f.array = array;
    if (array) f.field = parent && parent->is_repeated() ? parent : nullptr;
    else f.type = root ? root_ : parent ? parent->message_type() : nullptr;
    return true;
  }
  // The field the next value belongs to, when known.
  const FieldDescriptor* current_field() const { return frames_.empty() ? nullptr : frames_.back().field; }
  bool close() {
    frames_.pop_back();
    return true;
  }

  // The path of the value just read, through the first `depth` frames.
  std::string path_of(size_t depth, bool pending = false) const {
    std::string p = prefix_;
    for (size_t i = 0; i < depth; ++i) {
      const Frame& f = frames_[i];
      if (!f.array) p = join_path(p, f.field ? f.field->name() : f.key);  // proto names, as the rules use
      // An array's current element; for the innermost frame of a value not yet read, the next one.
      else p += "[" + std::to_string(pending && i + 1 == depth ? f.elements : f.elements - 1) + "]";
    }
    return p;
  }
  std::string path() const { return path_of(frames_.size()); }
  std::string pending_path() const { return path_of(frames_.size(), true); }

  // NaN, Infinity or -Infinity (in any case, or inf) where the lexer stopped, one
  // character into it ("-I" for -Infinity); empty when it is something else.
  std::string non_finite_literal(size_t position) const {
    for (const std::string_view literal : {"-infinity", "-inf", "infinity", "inf", "nan"})
      for (size_t back : {2, 1}) {
        if (position < back || position - back + literal.size() > text_.size()) continue;
        const std::string_view here = text_.substr(position - back, literal.size());
        bool same = true;
        for (size_t i = 0; i < literal.size() && same; ++i)
          same = std::tolower(static_cast<unsigned char>(here[i])) == literal[i];
        if (same) return std::string(here);
      }
    return "";
  }

  // The number that ends at `position`.
  std::string number_at(size_t position) const {
    size_t start = std::min(position, text_.size());
    while (start > 0 && std::strchr("0123456789+-.eE", text_[start - 1])) --start;
    return std::string(text_.substr(start, std::min(position, text_.size()) - start));
  }

  std::string where(size_t position) const {
    size_t line = 1, column = 1;
    for (size_t i = 0; i + 1 < position && i < text_.size(); ++i) {
      if (text_[i] == '\n') {
        ++line;
        column = 1;
      } else {
        ++column;
      }
    }
    return "line " + std::to_string(line) + ", column " + std::to_string(column);
  }
  // nlohmann's message without its "[json.exception.parse_error.101] parse error at ...: " preamble,
  // and without the "; last read: '...'" that quotes the input.
  static std::string reason(const nlohmann::detail::exception& error) {
    std::string m = error.what();
    const size_t colon = m.find(": ");
    if (colon != std::string::npos) m = m.substr(colon + 2);
    return m.substr(0, m.find("; last read:"));
  }

  [[noreturn]] static void fail(const std::string& path, const std::string& message) { throw InputError(path, message); }

  std::string_view text_;
  std::string prefix_;
  std::string document_;
  bool nested_arrays_;
  int outer_levels_;
 public:
  const Descriptor* root_ = nullptr;  // the message type of the top-level object, when known
  std::vector<Frame> frames_;
};

void check_structure(std::string_view json, const Descriptor& type, const std::string& path) {
  std::set<const Descriptor*> seen;
  StructureCheck check(json, path, may_nest_arrays(type, seen));
  check.root_ = &type;
  nlohmann::json::sax_parse(json.begin(), json.end(), &check);
}

// The field protobuf's error location names ("shapes[0].material.dielectricIor"
// in the names the JSON used), walked from the root type; `proto_path` gets the
// same location in proto names. Null when the location is not a field.
const FieldDescriptor* field_at(const Descriptor* type, const std::string& location, std::string* proto_path) {
  static const std::regex segment(R"(([A-Za-z0-9_]+)((?:\[[0-9]+\])*))");
  const FieldDescriptor* field = nullptr;
  std::string path;
  for (auto it = std::sregex_iterator(location.begin(), location.end(), segment); it != std::sregex_iterator(); ++it) {
    if (!type) return nullptr;
    const std::string name = (*it)[1].str();
    field = type->FindFieldByName(name);
    for (int i = 0; !field && i < type->field_count(); ++i)
      if (type->field(i)->json_name() == name) field = type->field(i);
    if (!field) return nullptr;
    path = join_path(path, field->name()) + (*it)[2].str();
    type = field->message_type();
  }
  *proto_path = path;
  return field;
}

bool is_integer_type(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_UINT32:
    case FieldDescriptor::CPPTYPE_INT64:
    case FieldDescriptor::CPPTYPE_UINT64: return true;
    default: return false;
  }
}

// The range of an integer type, narrowed by the field's rule: what "must be >= / <=" states.
std::pair<double, double> integer_bounds(const FieldDescriptor& f) {
  double lo = 0, hi = 0;
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_INT32: lo = -2147483648.0, hi = 2147483647.0; break;
    case FieldDescriptor::CPPTYPE_UINT32: lo = 0, hi = 4294967295.0; break;
    case FieldDescriptor::CPPTYPE_INT64: lo = -9223372036854775808.0, hi = 9223372036854775807.0; break;
    default: lo = 0, hi = 18446744073709551615.0; break;
  }
  const v1::Rule& rule = f.options().GetExtension(v1::rule);
  if (rule.has_min()) lo = std::max(lo, std::ceil(rule.min()));
  if (rule.has_gt()) lo = std::max(lo, std::floor(rule.gt()) + 1);
  if (rule.has_max()) hi = std::min(hi, std::floor(rule.max()));
  return {lo, hi};
}

// What is wrong with `value` (JSON text, as protobuf quotes it) for the field, in
// the words the rules use: "must be >= 1" for a width of -5 as for one of 0.
std::string type_error(const FieldDescriptor& f, const std::string& value) {
  const nlohmann::json v = nlohmann::json::parse(value, nullptr, false);
  if (is_integer_type(f)) {
    if (!v.is_number() || (v.is_number_float() && v.get<double>() != std::floor(v.get<double>())))
      return "must be an integer";
    const auto [lo, hi] = integer_bounds(f);
    return v.get<double>() < lo ? must_be(">=", lo) : must_be("<=", hi);
  }
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_FLOAT:
    case FieldDescriptor::CPPTYPE_DOUBLE: {
      if (!v.is_number()) return "must be a number";
      const v1::Rule& rule = f.options().GetExtension(v1::rule);
      if (rule.has_max() && v.get<double>() > rule.max()) return must_be("<=", rule.max());
      if (rule.has_min() && v.get<double>() < rule.min()) return must_be(">=", rule.min());
      return "out of range for a 32-bit float";
    }
    case FieldDescriptor::CPPTYPE_BOOL: return "must be true or false";
    case FieldDescriptor::CPPTYPE_STRING: return "must be a string";
    case FieldDescriptor::CPPTYPE_MESSAGE: return "must be a JSON object";
    case FieldDescriptor::CPPTYPE_ENUM: {
      std::string names;
      for (int i = 0; i < f.enum_type()->value_count(); ++i)
        names += (i ? ", " : "") + f.enum_type()->value(i)->name();
      return "must be one of " + names;
    }
    default: return "invalid value";
  }
}

}  // namespace

[[noreturn]] void throw_json_error(const std::string& status, const std::string& path, const Descriptor* root) {
  // Field errors look like "(a.b[2].c) name: what" or "(a.b): what".
  // Top-level unknown fields come without the parenthesised location.
  static const std::regex unknown(R"(^(?:\(([^)]*)\) )?([A-Za-z0-9_]+): Cannot find field\.?)");
  static const std::regex oneof(R"(^\(([^)]*)\):? ?.*oneof field '([A-Za-z0-9_]+)' is already set.*'([A-Za-z0-9_]+)')");
  static const std::regex invalid(R"(^\(([^)]*)\):? ?invalid value (.*) for type \S+$)");
  static const std::regex not_list(R"(^([A-Za-z0-9_.\[\]]+): Proto field is not repeating, cannot start list)");
  static const std::regex located(R"(^\(([^)]*)\):? ?(.*)$)");
  std::smatch m;
  // The location in proto names when it is a field of `root`, else as protobuf wrote it.
  const auto at = [&](const std::string& location, const FieldDescriptor** field = nullptr) {
    std::string proto_path;
    const FieldDescriptor* f = root ? field_at(root, location, &proto_path) : nullptr;
    if (field) *field = f;
    return join_path(path, f ? proto_path : location);
  };
  if (std::regex_search(status, m, unknown)) {
    const std::string parent = m[1].str().empty() ? "" : at(m[1].str());
    throw InputError(join_path(m[1].str().empty() ? path : parent, m[2].str()), "unknown field");
  }
  if (std::regex_search(status, m, oneof))
    throw InputError(at(m[1].str()), "sets more than one " + m[2].str() + " ('" + m[3].str() + "' after another); choose one");
  if (std::regex_search(status, m, invalid)) {
    const FieldDescriptor* field = nullptr;
    const std::string where = at(m[1].str(), &field);
    throw InputError(where, field ? type_error(*field, m[2].str()) : "invalid value " + m[2].str());
  }
  if (std::regex_search(status, m, not_list)) throw InputError(at(m[1].str()), "must not be a JSON array");
  if (std::regex_search(status, m, located)) {
    std::string message = m[2].str();
    if (message.empty()) message = "invalid value";
    throw InputError(at(m[1].str()), message);
  }
  if (status.find("Root element must be a message") != std::string::npos) throw InputError(path, "must be a JSON object");
  // Malformed JSON: the parser's first line says where.
  std::string first_line = status.substr(0, status.find('\n'));
  throw InputError(path, "malformed JSON: " + first_line);
}

void check_json_structure(std::string_view json, const std::string& document, bool nested_arrays, int outer_levels) {
  StructureCheck check(json, "", nested_arrays, document, outer_levels);
  nlohmann::json::sax_parse(json.begin(), json.end(), &check);
}

void parse_json_strict(std::string_view json, google::protobuf::Message& message, const std::string& path) {
  check_structure(json, *message.GetDescriptor(), path);
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), &message, options);
  if (!status.ok()) throw_json_error(std::string(status.message()), path, message.GetDescriptor());
}

}  // namespace snell
