#include "memory.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

namespace snell::worker {
namespace {

// A number from the first line of a file (cgroup limits), or 0.
uint64_t read_number(const char* path) {
  std::ifstream in(path);
  std::string text;
  if (!(in >> text) || text.empty() || !std::isdigit(static_cast<unsigned char>(text[0]))) return 0;  // "max"
  return std::stoull(text);
}

}  // namespace

uint64_t available_memory_bytes() {
  const uint64_t ram = uint64_t(sysconf(_SC_PHYS_PAGES)) * uint64_t(sysconf(_SC_PAGE_SIZE));
  uint64_t limit = ram;
  // cgroup v2, then v1; "no limit" reads as "max" or as a huge number.
  for (const char* path : {"/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"})
    if (const uint64_t cg = read_number(path); cg > 0) limit = std::min(limit, cg);
  return limit;
}

uint64_t default_memory_budget() { return uint64_t(double(available_memory_bytes()) * kDefaultBudgetShare); }

uint64_t resident_bytes() {
  std::ifstream in("/proc/self/statm");
  uint64_t size = 0, resident = 0;
  if (!(in >> size >> resident)) return 0;
  return resident * uint64_t(sysconf(_SC_PAGE_SIZE));
}

std::string megabytes(uint64_t bytes) {
  char out[32];
  std::snprintf(out, sizeof out, "%.1f MB", double(bytes) / 1e6);
  return out;
}

uint64_t parse_bytes(const std::string& text) {
  size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    throw std::invalid_argument("not a byte count: '" + text + "'");
  }
  std::string unit = text.substr(used);
  std::transform(unit.begin(), unit.end(), unit.begin(), [](unsigned char c) { return std::toupper(c); });
  if (unit.size() > 1 && unit.back() == 'B') unit.pop_back();
  if (unit.size() > 1 && unit.back() == 'I') unit.pop_back();
  if (unit == "B") unit.clear();
  const std::string units = "KMGT";
  double scale = 1;
  if (!unit.empty()) {
    const size_t power = units.find(unit);
    if (unit.size() != 1 || power == std::string::npos)
      throw std::invalid_argument("unknown unit in '" + text + "' (use K, M, G or T)");
    scale = std::pow(1024.0, double(power + 1));
  }
  if (!(value >= 1) || !std::isfinite(value * scale) || value * scale > 1.8e19)
    throw std::invalid_argument("byte count out of range: '" + text + "'");
  return uint64_t(value * scale);
}

}  // namespace snell::worker
