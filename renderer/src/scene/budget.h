// The time, memory and cancellation budget of one scene build (BuildOptions),
// checked between shapes, inside mesh import and before the BVH is built.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

#include "snell/scene.h"

namespace snell {

class BuildBudget {
 public:
  explicit BuildBudget(const BuildOptions& options);

  // Throws BuildAborted naming `field` when the build is cancelled or out of
  // time. Costs an atomic load and a clock read: call it between steps.
  void check(const std::string& field) const;
  // Throws BuildAborted when holding `bytes` in all would exceed the budget.
  void check_bytes(uint64_t bytes, const std::string& field) const;

  const MeshLimits& mesh_limits() const { return options_.mesh_limits; }

 private:
  using Clock = std::chrono::steady_clock;
  const BuildOptions& options_;
  Clock::time_point start_;
};

}  // namespace snell
