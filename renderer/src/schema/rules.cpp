#include "schema/rules.h"

#include <charconv>
#include <cmath>

#include <google/protobuf/util/json_util.h>

#include "scene.pb.h"
#include "snell/error.h"

namespace snell {
namespace {

using google::protobuf::FieldDescriptor;
using google::protobuf::Message;
using google::protobuf::Reflection;

const v1::Rule& rule_of(const FieldDescriptor& field) { return field.options().GetExtension(v1::rule); }

bool is_present(const Message& m, const FieldDescriptor& f) {
  const Reflection& r = *m.GetReflection();
  return f.is_repeated() ? r.FieldSize(m, &f) > 0 : r.HasField(m, &f);
}

// Parse the default's JSON text into this one field.
void set_default(Message& m, const FieldDescriptor& f, const std::string& json_value) {
  std::unique_ptr<Message> tmp(m.New());
  const std::string json = "{\"" + f.name() + "\": " + json_value + "}";
  const auto status = google::protobuf::util::JsonStringToMessage(json, tmp.get());
  if (!status.ok()) throw std::logic_error("bad default in scene.proto for " + f.full_name() + ": " + json);
  m.MergeFrom(*tmp);
}

void check_number(double v, const v1::Rule& rule, bool floating, const std::string& path) {
  if (floating && !std::isfinite(v)) throw InputError(path, "must be finite");
  if (rule.has_gt() && !(v > rule.gt())) throw InputError(path, must_be(">", rule.gt()));
  if (rule.has_min() && !(v >= rule.min())) throw InputError(path, must_be(">=", rule.min()));
  if (rule.has_max() && !(v <= rule.max())) throw InputError(path, must_be("<=", rule.max()));
}

double numeric_value(const Message& m, const FieldDescriptor& f, int index) {
  const Reflection& r = *m.GetReflection();
  const bool rep = f.is_repeated();
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_FLOAT: return rep ? r.GetRepeatedFloat(m, &f, index) : r.GetFloat(m, &f);
    case FieldDescriptor::CPPTYPE_DOUBLE: return rep ? r.GetRepeatedDouble(m, &f, index) : r.GetDouble(m, &f);
    case FieldDescriptor::CPPTYPE_INT32: return rep ? r.GetRepeatedInt32(m, &f, index) : r.GetInt32(m, &f);
    case FieldDescriptor::CPPTYPE_UINT32: return rep ? r.GetRepeatedUInt32(m, &f, index) : r.GetUInt32(m, &f);
    case FieldDescriptor::CPPTYPE_INT64: return double(rep ? r.GetRepeatedInt64(m, &f, index) : r.GetInt64(m, &f));
    case FieldDescriptor::CPPTYPE_UINT64: return double(rep ? r.GetRepeatedUInt64(m, &f, index) : r.GetUInt64(m, &f));
    default: return 0;
  }
}

bool is_numeric(const FieldDescriptor& f) {
  switch (f.cpp_type()) {
    case FieldDescriptor::CPPTYPE_FLOAT:
    case FieldDescriptor::CPPTYPE_DOUBLE:
    case FieldDescriptor::CPPTYPE_INT32:
    case FieldDescriptor::CPPTYPE_UINT32:
    case FieldDescriptor::CPPTYPE_INT64:
    case FieldDescriptor::CPPTYPE_UINT64: return true;
    default: return false;
  }
}

void check_count(const Message& m, const FieldDescriptor& f, const v1::Rule& rule, const std::string& path) {
  const int n = m.GetReflection()->FieldSize(m, &f);
  if (n == 0) return;  // absent; `required` is checked separately
  if (rule.len() && n != int(rule.len()))
    throw InputError(path, "must have " + std::to_string(rule.len()) + " values, has " + std::to_string(n));
  if (rule.len_multiple() && n % rule.len_multiple())
    throw InputError(path, "must have a multiple of " + std::to_string(rule.len_multiple()) + " values, has " +
                               std::to_string(n));
}

void check_field(const Message& m, const FieldDescriptor& f, const std::string& path) {
  const v1::Rule& rule = rule_of(f);
  const std::string fpath = join_path(path, f.name());
  const Reflection& r = *m.GetReflection();
  if (rule.required() && !is_present(m, f)) throw InputError(fpath, "required");
  const bool floating = f.cpp_type() == FieldDescriptor::CPPTYPE_FLOAT || f.cpp_type() == FieldDescriptor::CPPTYPE_DOUBLE;
  if (f.is_repeated()) {
    check_count(m, f, rule, fpath);
    const int n = r.FieldSize(m, &f);
    for (int i = 0; i < n; ++i) {
      const std::string epath = fpath + "[" + std::to_string(i) + "]";
      if (f.cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) check_rules(r.GetRepeatedMessage(m, &f, i), epath);
      else if (is_numeric(f)) check_number(numeric_value(m, f, i), rule, floating, epath);
    }
    return;
  }
  if (!r.HasField(m, &f) && !(is_numeric(f) && !f.has_presence())) return;
  if (f.cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE) check_rules(r.GetMessage(m, &f), fpath);
  else if (is_numeric(f)) check_number(numeric_value(m, f, 0), rule, floating, fpath);
}

}  // namespace

std::string join_path(const std::string& path, const std::string& name) {
  if (name.empty()) return path;
  if (path.empty() || name[0] == '[') return path + name;  // "shapes" + "[2]" -> "shapes[2]"
  return path + "." + name;
}

std::string number_text(double v) {
  // Integers up to 2^53 are exact in a double: print every digit, never 1.04858e+06.
  if (std::isfinite(v) && v == std::floor(v) && std::fabs(v) < 9007199254740992.0) {
    char buf[32];
    const auto end = std::to_chars(buf, buf + sizeof buf, static_cast<long long>(v)).ptr;
    return std::string(buf, end);
  }
  char buf[64];
  const auto end = std::to_chars(buf, buf + sizeof buf, v).ptr;  // shortest round-trip form
  return std::string(buf, end);
}

std::string must_be(const std::string& op, double bound) { return "must be " + op + " " + number_text(bound); }

void apply_rule_defaults(Message& m) {
  const auto* d = m.GetDescriptor();
  const Reflection& r = *m.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor& f = *d->field(i);
    const v1::Rule& rule = rule_of(f);
    if (!is_present(m, f) && !rule.default_value().empty()) set_default(m, f, rule.default_value());
    if (f.cpp_type() != FieldDescriptor::CPPTYPE_MESSAGE) continue;
    if (f.is_repeated()) {
      for (int k = 0; k < r.FieldSize(m, &f); ++k) apply_rule_defaults(*r.MutableRepeatedMessage(&m, &f, k));
    } else if (r.HasField(m, &f)) {
      apply_rule_defaults(*r.MutableMessage(&m, &f));
    }
  }
}

void check_rules(const Message& m, const std::string& path) {
  const auto* d = m.GetDescriptor();
  for (int i = 0; i < d->field_count(); ++i) check_field(m, *d->field(i), path);
}

}  // namespace snell
