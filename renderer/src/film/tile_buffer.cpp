#include <algorithm>
#include <cmath>

#include "snell/tile_buffer.h"

namespace snell {

TileBuffer::TileBuffer(Rect rect)
    : rect_(rect),
      sum_(size_t(rect.area()) * 3, 0.0),
      sum_sq_(size_t(rect.area()) * 3, 0.0),
      samples_(size_t(rect.area()), 0),
      replica_sum_(size_t(rect.area()) * kReplicas, 0.0) {}

void TileBuffer::add(int x, int y, uint64_t sample, float r, float g, float b) {
  const size_t i = size_t(y - rect_.y) * size_t(rect_.width) + size_t(x - rect_.x);
  // A NaN or Inf sample would poison the pixel for good: count it, add zero.
  if (!(std::isfinite(r) && std::isfinite(g) && std::isfinite(b))) {
    ++nonfinite_;
    r = g = b = 0;
  }
  double* s = &sum_[3 * i];
  double* q = &sum_sq_[3 * i];
  s[0] += r;
  s[1] += g;
  s[2] += b;
  q[0] += double(r) * r;
  q[1] += double(g) * g;
  q[2] += double(b) * b;
  ++samples_[i];
  replica_sum_[kReplicas * i + replica_of(sample)] += double(r) + double(g) + double(b);
}

void TileBuffer::merge(const TileBuffer& other) {
  const Rect& o = other.rect_;
  for (int row = 0; row < o.height; ++row) {
    const size_t src = size_t(row) * size_t(o.width);
    const size_t dst = size_t(o.y - rect_.y + row) * size_t(rect_.width) + size_t(o.x - rect_.x);
    for (int col = 0; col < o.width; ++col) {
      for (int c = 0; c < 3; ++c) {
        sum_[3 * (dst + col) + c] += other.sum_[3 * (src + col) + c];
        sum_sq_[3 * (dst + col) + c] += other.sum_sq_[3 * (src + col) + c];
      }
      samples_[dst + col] += other.samples_[src + col];
      for (uint32_t k = 0; k < kReplicas; ++k)
        replica_sum_[kReplicas * (dst + col) + k] += other.replica_sum_[kReplicas * (src + col) + k];
    }
  }
  nonfinite_ += other.nonfinite_;
}

double replica_variance(const double* replica_sum, uint32_t samples) {
  const uint32_t replicas = std::min<uint32_t>(samples, kReplicas);
  if (replicas < 2) return 0;
  // Means of the channel average: a channel sum over 3 n.
  const double n = samples, mean = [&] {
    double s = 0;
    for (uint32_t k = 0; k < kReplicas; ++k) s += replica_sum[k];
    return s / (3 * n);
  }();
  double spread = 0;
  for (uint32_t k = 0; k < replicas; ++k) {
    const double nk = double(replica_samples(samples, k));
    const double d = replica_sum[k] / (3 * nk) - mean;
    spread += nk * d * d;
  }
  return spread / ((replicas - 1) * n);
}

double ErrorEstimate::rel_error() const { return std::sqrt(std::max(0.0, rel_mse)); }

ErrorSums error_sums(const TileBuffer& buffer) {
  ErrorSums sums;
  const auto& samples = buffer.samples();
  for (size_t i = 0; i < samples.size(); ++i) {
    if (samples[i] < 2) continue;
    const double* rs = &buffer.replica_sum()[kReplicas * i];
    double total = 0;
    for (uint32_t k = 0; k < kReplicas; ++k) total += rs[k];
    const double mean = total / (3 * double(samples[i]));
    const double term = replica_variance(rs, samples[i]) / (mean * mean + kRelMseEps);
    sums.terms += term;
    sums.squares += term * term;
    ++sums.pixels;
  }
  return sums;
}

ErrorEstimate error_estimate(const ErrorSums& sums) {
  ErrorEstimate e;
  e.pixels = sums.pixels;
  if (sums.pixels == 0) return e;
  const double n = double(sums.pixels);
  e.rel_mse = sums.terms / n;
  const double var = n > 1 ? std::max(0.0, (sums.squares - sums.terms * e.rel_mse) / (n - 1)) : 0.0;
  const double half = kConfidenceZ * std::sqrt(var / n);
  e.rel_mse_low = std::max(0.0, e.rel_mse - half);
  e.rel_mse_high = e.rel_mse + half;
  return e;
}

}  // namespace snell
