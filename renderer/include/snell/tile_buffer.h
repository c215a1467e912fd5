// Per-pixel sums of sample values for a rectangle of the image.
// Free of protobuf so image I/O (OpenImageIO) can include it.
#pragma once

#include <cstdint>
#include <vector>

namespace snell {

// Randomised QMC needs independent replicas to estimate its error: the
// samples of a pixel are dealt to kReplicas replicas, each with its own
// scramble (core/sampler.h camera_sampler), and the spread of the replicas'
// means is the error estimate (ErrorEstimate). Sample i goes to replica i mod
// kReplicas, so every replica grows by one sample in every kReplicas and a
// pixel's replica counts follow from its sample count.
//
// Why 2. Replicas cost error: one Owen-scrambled sequence of n samples beats K
// independent ones of n/K, whose mean has K^(a-1) times the relMSE where the
// error falls as n^-a (a = 1 for independent samples, about 1.5 for an edge in
// a pixel). Measured (tests/renderer/test_error_estimate.cpp ReplicaCost, an
// edge integrand, 64-1024 spp): K = 2 costs 1.4-1.5x the relMSE of one
// sequence, 4 costs 2.1x, 8 costs 2.8-3.1x, 16 costs 4x; on the Cornell box at
// 32x32 and 64 spp, 8 replicas cost 3.3x and glass (caustics, a ~ 1) nothing.
// Fewer replicas make each pixel's estimate noisier (K - 1 degrees of
// freedom), but the image's relMSE estimate is a mean over every pixel, which
// is where targets are set, and there 1 degree of freedom per pixel is enough
// (its interval says how sure it is). So the fewest replicas that can see
// their spread: 2.
inline constexpr uint32_t kReplicas = 2;
constexpr uint32_t replica_of(uint64_t sample) { return uint32_t(sample % kReplicas); }
// Samples of replica `replica` among a pixel's first n samples.
constexpr uint64_t replica_samples(uint64_t n, uint32_t replica) {
  return n / kReplicas + (replica < n % kReplicas ? 1 : 0);
}

struct Rect {
  int x = 0, y = 0, width = 0, height = 0;
  int64_t area() const { return int64_t(width) * height; }
};

// Per-pixel sums of sample values, in double: they are merged across tiles,
// passes and workers. A NaN or Inf sample is counted and added as zero, so the
// sample count stays exactly what was asked.
class TileBuffer {
 public:
  TileBuffer() = default;
  explicit TileBuffer(Rect rect);

  const Rect& rect() const { return rect_; }
  // Add the value of pixel (x, y)'s sample `sample` (image coordinates).
  void add(int x, int y, uint64_t sample, float r, float g, float b);
  // Add another buffer whose rectangle lies inside this one's.
  void merge(const TileBuffer& other);
  // Samples that were NaN or Inf and were added as zero by the caller.
  void count_nonfinite(uint64_t n) { nonfinite_ += n; }

  std::vector<double>& sum() { return sum_; }  // RGB per pixel, row-major
  std::vector<double>& sum_sq() { return sum_sq_; }
  std::vector<uint32_t>& samples() { return samples_; }
  // Per pixel and replica (kReplicas per pixel, row-major): the sum of the
  // replica's samples' channel sums r + g + b. The error estimate is on the
  // channel average, like relMSE, so one double per replica suffices.
  std::vector<double>& replica_sum() { return replica_sum_; }
  const std::vector<double>& replica_sum() const { return replica_sum_; }
  const std::vector<double>& sum() const { return sum_; }
  const std::vector<double>& sum_sq() const { return sum_sq_; }
  const std::vector<uint32_t>& samples() const { return samples_; }
  uint64_t nonfinite() const { return nonfinite_; }

 private:
  Rect rect_;
  std::vector<double> sum_, sum_sq_;
  std::vector<uint32_t> samples_;
  std::vector<double> replica_sum_;
  uint64_t nonfinite_ = 0;
};

// The error of the image's mean from the spread of its replicas, on the
// per-pixel channel average m: for each pixel, with n samples in all and n_r
// in replica r, whose mean is m_r,
//   var_of_mean = sum_r n_r (m_r - m)^2 / ((K - 1) n)
// (K replicas with samples), unbiased when Var(m_r) scales as 1/n_r, and
// exactly the batch-means formula sum_r (m_r - m)^2 / (K (K - 1)) when the
// replicas are equal. The image's relMSE estimate is the mean over pixels of
// var_of_mean / (m^2 + eps), eps = 1e-2, like the measured relMSE. Its
// confidence interval is over pixels: the pixels' terms are independent
// (each pixel has its own scrambles), so by the central limit theorem the
// mean is within z = 1.96 of its standard error sd(terms)/sqrt(pixels) with
// 95% probability. It is the variance only: a biased estimator (photon
// mapping's radius) shows its bias in none of these numbers.
struct ErrorEstimate {
  double rel_mse = 0;            // estimate of the image relMSE
  double rel_mse_low = 0, rel_mse_high = 0;  // its 95% confidence interval
  uint64_t pixels = 0;           // pixels with an estimate (samples in >= 2 replicas)
  double rel_error() const;      // sqrt(rel_mse), the unit users set targets in
};
inline constexpr double kRelMseEps = 1e-2;
inline constexpr double kConfidenceZ = 1.96;
// Per-pixel variance of the mean of the channel average (0 where fewer than 2
// replicas have samples).
double replica_variance(const double* replica_sum, uint32_t samples);
// Sums over a buffer's pixels of the relMSE terms and their squares, which add
// over tiles: ErrorEstimate from_error_sums(...) finishes them.
struct ErrorSums {
  double terms = 0, squares = 0;
  uint64_t pixels = 0;
  ErrorSums& operator+=(const ErrorSums& o) {
    terms += o.terms;
    squares += o.squares;
    pixels += o.pixels;
    return *this;
  }
};
ErrorSums error_sums(const TileBuffer& buffer);
ErrorEstimate error_estimate(const ErrorSums& sums);
inline ErrorEstimate error_estimate(const TileBuffer& buffer) { return error_estimate(error_sums(buffer)); }

}  // namespace snell
