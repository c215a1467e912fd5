// Per-pixel sums of sample values for a rectangle of the image.
// Free of protobuf so image I/O (OpenImageIO) can include it.
#pragma once

#include <cstdint>
#include <vector>

namespace snell {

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
  // Add one sample value to pixel (x, y) in image coordinates.
  void add(int x, int y, float r, float g, float b);
  // Add another buffer whose rectangle lies inside this one's.
  void merge(const TileBuffer& other);
  // Samples that were NaN or Inf and were added as zero by the caller.
  void count_nonfinite(uint64_t n) { nonfinite_ += n; }

  std::vector<double>& sum() { return sum_; }  // RGB per pixel, row-major
  std::vector<double>& sum_sq() { return sum_sq_; }
  std::vector<uint32_t>& samples() { return samples_; }
  const std::vector<double>& sum() const { return sum_; }
  const std::vector<double>& sum_sq() const { return sum_sq_; }
  const std::vector<uint32_t>& samples() const { return samples_; }
  uint64_t nonfinite() const { return nonfinite_; }

 private:
  Rect rect_;
  std::vector<double> sum_, sum_sq_;
  std::vector<uint32_t> samples_;
  uint64_t nonfinite_ = 0;
};

}  // namespace snell
