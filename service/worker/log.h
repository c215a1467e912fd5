// One line per event on stderr, with a timestamp; safe from any thread.
#pragma once

#include <sstream>
#include <string>

namespace snell::worker {

void log_line(const std::string& text);

template <typename... Args>
void log(const Args&... args) {
  std::ostringstream out;
  (out << ... << args);
  log_line(out.str());
}

}  // namespace snell::worker
