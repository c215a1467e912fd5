// Deterministic low-discrepancy samples: padded, shuffled, Owen-scrambled Sobol
// (Burley, "Practical Hash-based Owen Scrambling", JCGT 2020).
//
// Stratification pays in the first dimensions (pixel, lens of the first
// bounces); past kSobolDimensions a sample is a plain 64-bit hash of the same
// (key, index, dimension), which costs a tenth as much.
//
// A sample depends only on (seed, stream key, sample index, dimension). For
// camera paths the stream key is the pixel, which is what makes an image the
// same whatever the tile size, thread count or tile order. Each pair of
// dimensions uses the first two Sobol dimensions with its own index shuffle and
// scramble, so dimensions are decorrelated and each 2D projection is stratified.
#pragma once

#include <cstdint>

namespace snell {

struct Vec2f {
  float x, y;
};

// 64-bit mix (splitmix64 finaliser): every input bit affects every output bit.
constexpr uint64_t mix64(uint64_t v) {
  v ^= v >> 30;
  v *= 0xbf58476d1ce4e5b9ull;
  v ^= v >> 27;
  v *= 0x94d049bb133111ebull;
  v ^= v >> 31;
  return v;
}
constexpr uint64_t hash_combine(uint64_t a, uint64_t b) { return mix64(a ^ (mix64(b) + 0x9e3779b97f4a7c15ull)); }

// What a sample stream is for; keeps camera, photon and other streams apart.
enum class Stream : uint64_t { Camera = 1, Photon = 2, Test = 3 };

inline constexpr uint32_t kSobolDimensions = 16;

class Sampler {
 public:
  // key: for camera streams the pixel (y * width + x); for photons the pass.
  Sampler(uint64_t seed, Stream stream, uint64_t key, uint64_t index);

  float next_1d();
  Vec2f next_2d();

  // The same stream at another sample index, continuing after the dimensions
  // used so far. Split ray k of camera sample s uses index s * split + k, so the
  // split rays of one sample are stratified against each other.
  Sampler at_index(uint64_t index) const;
  // Skip to a fixed dimension, so that paths of different shapes stay aligned.
  void set_dimension(uint32_t dim) { dim_ = dim; }
  uint32_t dimension() const { return dim_; }
  uint64_t index() const { return index_; }

 private:
  Sampler(uint64_t scramble_key, uint64_t index, uint32_t dim) : key_(scramble_key), index_(index), dim_(dim) {}
  struct Seeds {
    uint32_t shuffle, x, y;
  };
  Seeds seeds(uint32_t dim, bool two) const;
  uint64_t hashed(uint32_t dim) const;

  uint64_t key_;    // hash of (seed, stream, key)
  uint64_t index_;  // sample index
  uint32_t dim_ = 0;
};

// Exposed for tests: the building blocks of the sequence.
uint32_t sobol_2d_component(uint32_t index, int axis);
uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed);

}  // namespace snell
