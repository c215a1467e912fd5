#include "scene/budget.h"

namespace snell {

BuildBudget::BuildBudget(const BuildOptions& options) : options_(options), start_(Clock::now()) {}

void BuildBudget::check(const std::string& field) const {
  if (options_.cancel && options_.cancel->load(std::memory_order_relaxed))
    throw BuildAborted(BuildAborted::Reason::kCancelled, field, "scene build cancelled");
  if (options_.max_seconds > 0 &&
      std::chrono::duration<double>(Clock::now() - start_).count() > options_.max_seconds)
    throw BuildAborted(BuildAborted::Reason::kOverTime, field,
                       "scene build took longer than its budget of " + std::to_string(options_.max_seconds) + " s");
}

void BuildBudget::check_bytes(uint64_t bytes, const std::string& field) const {
  if (options_.max_bytes > 0 && bytes > options_.max_bytes)
    throw BuildAborted(BuildAborted::Reason::kOverMemory, field,
                       "scene needs " + std::to_string(bytes) + " bytes, over its budget of " +
                           std::to_string(options_.max_bytes) + " bytes");
}

}  // namespace snell
