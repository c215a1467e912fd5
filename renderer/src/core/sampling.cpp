#include "core/sampling.h"

#include <algorithm>

namespace snell {

Distribution1D::Distribution1D(const std::vector<double>& weights) {
  for (double w : weights) total_ += w;
  if (weights.empty() || !(total_ > 0)) return;
  cdf_.resize(weights.size());
  pmf_.resize(weights.size());
  double running = 0;
  for (size_t i = 0; i < weights.size(); ++i) {
    running += weights[i];
    cdf_[i] = float(running / total_);
    pmf_[i] = float(weights[i] / total_);
  }
  cdf_.back() = 1.0f;
}

int Distribution1D::sample(float u, float* probability, float* u_remapped) const {
  const int n = int(cdf_.size());
  int i = int(std::upper_bound(cdf_.begin(), cdf_.end(), u) - cdf_.begin());
  i = std::min(i, n - 1);
  // Never return an entry of zero weight, even at a float boundary.
  while (i > 0 && pmf_[i] == 0) --i;
  while (i < n - 1 && pmf_[i] == 0) ++i;
  const float lo = i > 0 ? cdf_[i - 1] : 0.0f;
  *probability = pmf_[i];  // never zero: zero-weight entries were skipped above
  // Rounding can put the remapped number a hair outside [0, 1); clamp it to
  // the floats just inside (kOneBelow is the largest float below 1).
  constexpr float kOneBelow = 0x1.fffffep-1f;
  *u_remapped = std::clamp((u - lo) / pmf_[i], 0.0f, kOneBelow);
  return i;
}

}  // namespace snell
