// How much memory the worker may use for its caches, and how much it uses.
#pragma once

#include <cstdint>
#include <string>

namespace snell::worker {

// The memory this process may use: the machine's RAM, or the cgroup's limit
// (a container's) when that is lower.
uint64_t available_memory_bytes();
// The default memory budget of the worker's caches: this share of the memory
// available, leaving the rest to rendering, the OS and other processes.
inline constexpr double kDefaultBudgetShare = 0.5;
uint64_t default_memory_budget();
// The resident set size of this process now (0 where /proc is missing).
uint64_t resident_bytes();
// "1073741824", "512M", "4G", "1.5GiB": a byte count with an optional binary
// suffix (K, M, G, T; "B", "iB" allowed). Throws std::invalid_argument.
uint64_t parse_bytes(const std::string& text);
// "12.3 MB", for messages.
std::string megabytes(uint64_t bytes);

}  // namespace snell::worker
