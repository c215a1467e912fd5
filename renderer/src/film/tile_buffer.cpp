#include <cmath>

#include "snell/tile_buffer.h"

namespace snell {

TileBuffer::TileBuffer(Rect rect)
    : rect_(rect),
      sum_(size_t(rect.area()) * 3, 0.0),
      sum_sq_(size_t(rect.area()) * 3, 0.0),
      samples_(size_t(rect.area()), 0) {}

void TileBuffer::add(int x, int y, float r, float g, float b) {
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
    }
  }
  nonfinite_ += other.nonfinite_;
}

}  // namespace snell
