// The strict JSON parser: a structural pass of our own (depth, numbers,
// duplicate keys, encoding) with the field path of every error, then
// protobuf's JSON mapping with its errors turned into InputError.
#include "schema/json.h"

#include <cctype>
#include <cstring>
#include <regex>
#include <set>
#include <unordered_set>
#include <vector>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/util/json_util.h>
#include <nlohmann/json.hpp>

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
};

// SAX handler that checks the structure and throws InputError naming the path.
class StructureCheck final : public nlohmann::json_sax<nlohmann::json> {
 public:
  StructureCheck(std::string_view text, std::string prefix, bool nested_arrays)
      : text_(text), prefix_(std::move(prefix)), nested_arrays_(nested_arrays) {}

  bool null() override { return value(); }
  bool boolean(bool) override { return value(); }
  bool number_integer(number_integer_t) override { return value(); }
  bool number_unsigned(number_unsigned_t) override { return value(); }
  bool number_float(number_float_t, const string_t&) override { return value(); }
  bool string(string_t&) override { return value(); }
  bool binary(binary_t&) override { return value(); }

  bool start_object(std::size_t) override { return open(false); }
  bool key(string_t& k) override {
    Frame& f = frames_.back();
    f.key = k;
    f.awaiting_key = false;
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
    fail(prefix_, "malformed JSON at " + where(position) + ": " + reason(error));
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
    value();
    if (int(frames_.size()) >= kMaxJsonDepth)
      fail(path(), "nested deeper than " + std::to_string(kMaxJsonDepth) + " levels of objects and arrays");
    frames_.emplace_back();
    frames_.back().array = array;
    return true;
  }
  bool close() {
    frames_.pop_back();
    return true;
  }

  // The path of the value just read, through the first `depth` frames.
  std::string path_of(size_t depth, bool pending = false) const {
    std::string p = prefix_;
    for (size_t i = 0; i < depth; ++i) {
      const Frame& f = frames_[i];
      if (!f.array) p = join_path(p, f.key);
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
  bool nested_arrays_;
  std::vector<Frame> frames_;
};

void check_structure(std::string_view json, const Descriptor& type, const std::string& path) {
  std::set<const Descriptor*> seen;
  StructureCheck check(json, path, may_nest_arrays(type, seen));
  nlohmann::json::sax_parse(json.begin(), json.end(), &check);
}

}  // namespace

[[noreturn]] void throw_json_error(const std::string& status, const std::string& path) {
  // Field errors look like "(a.b[2].c) name: what" or "(a.b): what".
  // Top-level unknown fields come without the parenthesised location.
  static const std::regex unknown(R"(^(?:\(([^)]*)\) )?([A-Za-z0-9_]+): Cannot find field\.?)");
  static const std::regex oneof(R"(^\(([^)]*)\):? ?.*oneof field '([A-Za-z0-9_]+)' is already set.*'([A-Za-z0-9_]+)')");
  static const std::regex located(R"(^\(([^)]*)\):? ?(.*)$)");
  std::smatch m;
  if (std::regex_search(status, m, unknown))
    throw InputError(join_path(path, join_path(m[1].str(), m[2].str())), "unknown field");
  if (std::regex_search(status, m, oneof))
    throw InputError(join_path(path, m[1].str()),
                     "sets more than one " + m[2].str() + " ('" + m[3].str() + "' after another); choose one");
  if (std::regex_search(status, m, located)) {
    std::string message = m[2].str();
    if (message.empty()) message = "invalid value";
    throw InputError(join_path(path, m[1].str()), message);
  }
  // Malformed JSON: the parser's first line says where.
  std::string first_line = status.substr(0, status.find('\n'));
  throw InputError(path, "malformed JSON: " + first_line);
}

void parse_json_strict(std::string_view json, google::protobuf::Message& message, const std::string& path) {
  check_structure(json, *message.GetDescriptor(), path);
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), &message, options);
  if (!status.ok()) throw_json_error(std::string(status.message()), path);
}

}  // namespace snell
