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

// "a.b" + "c" -> "a.b.c"; "" + "c" -> "c"; "a" + "" -> "a"; "a" + "[1]" -> "a[1]".
std::string join_path(const std::string& path, const std::string& name);

// The one wording of a bound, for every rule and every service limit: "must be
// >= 1", "must be <= 1048576" (integers as integers, other numbers in the
// shortest form that reads back the same). `op` is ">", ">=", "<" or "<=".
std::string must_be(const std::string& op, double bound);
// A number as must_be prints it.
std::string number_text(double v);

}  // namespace snell
