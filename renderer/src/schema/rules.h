// Defaults and checks driven by the (rule) options in scene.proto, for any
// message: the scene, and the integrators' parameter messages alike.
#pragma once

#include <string>

#include <google/protobuf/message.h>

namespace snell {

// Set every absent field that has a default_value, recursing into present
// sub-messages.
void apply_rule_defaults(google::protobuf::Message& message);
// Check required, len, len_multiple, min, gt, max, and that every float is
// finite. Throws InputError with the field path, prefixed by `path`.
void check_rules(const google::protobuf::Message& message, const std::string& path = "");

// "a.b" + "c" -> "a.b.c"; "" + "c" -> "c".
std::string join_path(const std::string& path, const std::string& name);

}  // namespace snell
