// The strict JSON parser: protobuf's JSON mapping with its errors turned into
// InputError with the field path.
#include "schema/json.h"

#include <regex>

#include <google/protobuf/util/json_util.h>

#include "schema/rules.h"
#include "snell/error.h"

namespace snell {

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
  google::protobuf::util::JsonParseOptions options;
  options.ignore_unknown_fields = false;
  const auto status = google::protobuf::util::JsonStringToMessage(
      google::protobuf::StringPiece(json.data(), json.size()), &message, options);
  if (!status.ok()) throw_json_error(std::string(status.message()), path);
}

}  // namespace snell
