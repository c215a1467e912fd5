// Strict JSON parsing for any message, with errors turned into InputError
// carrying the field path. Protobuf machinery, free of anything scene-specific.
#pragma once

#include <string>
#include <string_view>

#include <google/protobuf/message.h>

namespace snell {

// How deeply objects and arrays may nest. A scene nests 6 deep
// (shapes[i].material.rough_conductor.reflectance[j] inside the top object);
// the bound leaves room for the schema to grow and keeps every parser that
// recurses (protobuf's among them) far from the end of its stack.
inline constexpr int kMaxJsonDepth = 32;

// Parse json into message; unknown fields and wrong types are errors. The
// path in the error is prefixed by `path` (e.g. "params").
//
// Before protobuf sees the text it is checked for what protobuf's JSON parser
// lets through or reports without a field: nesting deeper than kMaxJsonDepth,
// numbers that overflow a double, bare NaN and Infinity, duplicate keys, an
// array directly inside an array (which the JSON mapping never has unless the
// message uses google.protobuf.Value or ListValue), invalid UTF-8 and lone
// surrogates.
void parse_json_strict(std::string_view json, google::protobuf::Message& message, const std::string& path = "");

// Turn a message of protobuf's JSON parser, such as
// "(shapes[0].material.dielectric) bogus: Cannot find field.", into an
// InputError for "shapes[0].material.dielectric.bogus". Exposed for tests.
[[noreturn]] void throw_json_error(const std::string& status_message, const std::string& path);

}  // namespace snell
