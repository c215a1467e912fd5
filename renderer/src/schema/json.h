// Strict JSON parsing for any message, with errors turned into InputError
// carrying the field path. Protobuf machinery, free of anything scene-specific.
#pragma once

#include <string>
#include <string_view>

#include <google/protobuf/message.h>

namespace snell {

// Parse json into message; unknown fields and wrong types are errors. The
// path in the error is prefixed by `path` (e.g. "params").
void parse_json_strict(std::string_view json, google::protobuf::Message& message, const std::string& path = "");

// Turn a message of protobuf's JSON parser, such as
// "(shapes[0].material.dielectric) bogus: Cannot find field.", into an
// InputError for "shapes[0].material.dielectric.bogus". Exposed for tests.
[[noreturn]] void throw_json_error(const std::string& status_message, const std::string& path);

}  // namespace snell
