#include "integrators/split.h"

#include <algorithm>
#include <cmath>

namespace snell {

void divide_split_budget(uint32_t budget, const float* shares, int n, float u, BranchBudget* out) {
  if (n == 1) {
    out[0] = {budget, 1.0f};  // total internal reflection or a mirror: everything to the one branch
    return;
  }
  const double expected_first = double(budget) * double(shares[0]);
  const double expected_second = double(budget) - expected_first;
  const uint32_t first = uint32_t(std::clamp(std::floor(expected_first + double(u)), 0.0, double(budget)));
  out[0] = {first, first > 0 ? float(1.0 / std::min(1.0, expected_first)) : 0.0f};
  out[1] = {budget - first, budget - first > 0 ? float(1.0 / std::min(1.0, expected_second)) : 0.0f};
}

}  // namespace snell
