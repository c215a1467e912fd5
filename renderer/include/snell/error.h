// The one error type for bad input. It carries the path of the offending field
// (for example "shapes[3].material.dielectric.ior"), so the CLI can print it
// and exit 2, the worker can fail the job with it and the API can return it.
#pragma once

#include <stdexcept>
#include <string>

namespace snell {

class InputError : public std::runtime_error {
 public:
  InputError(std::string field, const std::string& message)
      : std::runtime_error(field.empty() ? message : field + ": " + message),
        field_(std::move(field)),
        message_(message) {}
  // Path of the offending field; empty when the input as a whole is bad.
  const std::string& field() const { return field_; }
  // The message without the field path.
  const std::string& message() const { return message_; }

 private:
  std::string field_;
  std::string message_;
};

}  // namespace snell
