// Fixed-size arrays for batches of work in structure-of-arrays form: each
// field of a batch is an array of its own, aligned for the widest vector unit
// and padded so vector loops never need a scalar tail.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <new>

#include "core/math.h"

namespace snell {

inline constexpr size_t kLaneAlignment = 64;  // one AVX-512 vector, one cache line
inline constexpr size_t kLanePadding = 16;    // capacities are multiples of the widest vector's float lanes

inline size_t padded_lanes(size_t n) { return (n + kLanePadding - 1) / kLanePadding * kLanePadding; }

// An aligned array of trivially copyable T that never grows.
template <typename T>
class LaneArray {
 public:
  LaneArray() = default;
  explicit LaneArray(size_t n) { reset(n); }
  LaneArray(const LaneArray&) = delete;
  LaneArray& operator=(const LaneArray&) = delete;
  ~LaneArray() { std::free(data_); }

  void reset(size_t n) {
    std::free(data_);
    size_ = padded_lanes(n);
    const size_t bytes = (size_ * sizeof(T) + kLaneAlignment - 1) / kLaneAlignment * kLaneAlignment;
    data_ = static_cast<T*>(std::aligned_alloc(kLaneAlignment, bytes > 0 ? bytes : kLaneAlignment));
    if (!data_) throw std::bad_alloc();
    std::memset(static_cast<void*>(data_), 0, bytes);
  }
  T& operator[](size_t i) { return data_[i]; }
  const T& operator[](size_t i) const { return data_[i]; }
  T* data() { return data_; }
  const T* data() const { return data_; }
  size_t size() const { return size_; }
  size_t bytes() const { return size_ * sizeof(T); }

 private:
  T* data_ = nullptr;
  size_t size_ = 0;
};

// Three float arrays read and written as Vec3 or Rgb.
struct Vec3Lanes {
  LaneArray<float> x, y, z;
  void reset(size_t n) {
    x.reset(n);
    y.reset(n);
    z.reset(n);
  }
  Vec3 get(size_t i) const { return {x[i], y[i], z[i]}; }
  void set(size_t i, Vec3 v) {
    x[i] = v.x;
    y[i] = v.y;
    z[i] = v.z;
  }
  void copy(size_t to, size_t from) {
    x[to] = x[from];
    y[to] = y[from];
    z[to] = z[from];
  }
  size_t bytes() const { return 3 * x.bytes(); }
};

struct RgbLanes {
  LaneArray<float> r, g, b;
  void reset(size_t n) {
    r.reset(n);
    g.reset(n);
    b.reset(n);
  }
  Rgb get(size_t i) const { return {r[i], g[i], b[i]}; }
  void set(size_t i, Rgb v) {
    r[i] = v.r;
    g[i] = v.g;
    b[i] = v.b;
  }
  void copy(size_t to, size_t from) {
    r[to] = r[from];
    g[to] = g[from];
    b[to] = b[from];
  }
  size_t bytes() const { return 3 * r.bytes(); }
};

}  // namespace snell
