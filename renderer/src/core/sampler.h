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

#include "snell/tile_buffer.h"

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

namespace sobol {

constexpr uint32_t reverse_bits(uint32_t v) {
  v = ((v >> 1) & 0x55555555u) | ((v & 0x55555555u) << 1);
  v = ((v >> 2) & 0x33333333u) | ((v & 0x33333333u) << 2);
  v = ((v >> 4) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4);
  v = ((v >> 8) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8);
  return (v >> 16) | (v << 16);
}

// Burley's improved Laine-Karras hash: an Owen scramble in reversed bit order.
constexpr uint32_t laine_karras_permutation(uint32_t x, uint32_t seed) {
  x += seed;
  x ^= x * 0x6c50b47cu;
  x ^= x * 0xb82f1e52u;
  x ^= x * 0xc7afe638u;
  x ^= x * 0x8d22f6e6u;
  return x;
}

// Generator matrix columns of Sobol dimension 2 (primitive polynomial x + 1):
// v_0 = 1 << 31, v_k = v_{k-1} ^ (v_{k-1} >> 1). The product with an index is
// the XOR of the columns of its set bits; tabulated a byte at a time, it is
// four lookups instead of a 32-step loop (the loop was a third of render time).
struct Dim2Table {
  uint32_t by_byte[4][256];
  constexpr Dim2Table() : by_byte() {
    uint32_t v[32] = {};
    v[0] = 1u << 31;
    for (int k = 1; k < 32; ++k) v[k] = v[k - 1] ^ (v[k - 1] >> 1);
    for (int b = 0; b < 4; ++b)
      for (int value = 0; value < 256; ++value) {
        uint32_t x = 0;
        for (int bit = 0; bit < 8; ++bit)
          if (value & (1 << bit)) x ^= v[8 * b + bit];
        by_byte[b][value] = x;
      }
  }
};
inline constexpr Dim2Table kDim2;

constexpr uint32_t dim2(uint32_t index) {
  return kDim2.by_byte[0][index & 0xFF] ^ kDim2.by_byte[1][(index >> 8) & 0xFF] ^
         kDim2.by_byte[2][(index >> 16) & 0xFF] ^ kDim2.by_byte[3][index >> 24];
}

// reverse_bits(dim2(index)) without the table, for vector code: the index's
// bits are the coefficients of a polynomial B(y), dimension 2 is B(1 + x) in
// reversed bit order (v_k = (1 + x)^k), and the shift to y + 1 over GF(2) is
// five masked xor-shifts.
constexpr uint32_t dim2_reversed(uint32_t v) {
  v ^= (v >> 1) & 0x55555555u;
  v ^= (v >> 2) & 0x33333333u;
  v ^= (v >> 4) & 0x0F0F0F0Fu;
  v ^= (v >> 8) & 0x00FF00FFu;
  return v ^ ((v >> 16) & 0x0000FFFFu);
}

// 24 bits fill a float's mantissa exactly; the result is always < 1.
constexpr float to_unit_float(uint32_t bits) { return static_cast<float>(bits >> 8) * 0x1p-24f; }

}  // namespace sobol

class Sampler {
 public:
  // key: for camera streams the pixel (y * width + x); for photons the pass.
  Sampler(uint64_t seed, Stream stream, uint64_t key, uint64_t index)
      : key_(hash_combine(hash_combine(seed, static_cast<uint64_t>(stream)), key)), index_(index) {}

  // Inline: the path tracer draws several of these per ray.
  float next_1d() {
    if (dim_ >= kSobolDimensions) return sobol::to_unit_float(uint32_t(hashed(dim_++)));
    const Seeds s = seeds(dim_++, false);
    // Dimension 1 of the shuffled index is its bit reversal: the reversals cancel.
    const uint32_t i = shuffled_index(s.shuffle);
    return sobol::to_unit_float(sobol::reverse_bits(sobol::laine_karras_permutation(i, s.x)));
  }
  Vec2f next_2d() {
    if (dim_ >= kSobolDimensions) {
      const uint64_t h = hashed(dim_);
      dim_ += 2;
      return {sobol::to_unit_float(uint32_t(h)), sobol::to_unit_float(uint32_t(h >> 32))};
    }
    const Seeds s = seeds(dim_, true);
    dim_ += 2;
    const uint32_t i = shuffled_index(s.shuffle);
    const uint32_t x = sobol::reverse_bits(sobol::laine_karras_permutation(i, s.x));
    const uint32_t y =
        sobol::reverse_bits(sobol::laine_karras_permutation(sobol::reverse_bits(sobol::dim2(i)), s.y));
    return {sobol::to_unit_float(x), sobol::to_unit_float(y)};
  }

  // The same stream at another sample index, continuing after the dimensions
  // used so far. Split ray k of camera sample s uses index s * split + k, so the
  // split rays of one sample are stratified against each other.
  Sampler at_index(uint64_t index) const { return Sampler(key_, index, dim_); }
  // Skip to a fixed dimension, so that paths of different shapes stay aligned.
  void set_dimension(uint32_t dim) { dim_ = dim; }
  uint32_t dimension() const { return dim_; }
  uint64_t index() const { return index_; }

  // The whole state, so that a batch of paths can keep it in arrays:
  // Sampler::resume(s.scramble_key(), s.index(), s.dimension()) continues s.
  uint64_t scramble_key() const { return key_; }
  static Sampler resume(uint64_t scramble_key, uint64_t index, uint32_t dim) {
    return Sampler(scramble_key, index, dim);
  }

 private:
  Sampler(uint64_t scramble_key, uint64_t index, uint32_t dim) : key_(scramble_key), index_(index), dim_(dim) {}
  struct Seeds {
    uint32_t shuffle, x, y;
  };
  // Seeds of a dimension: one 64-bit mix gives the index shuffle's and the x
  // scramble's, a second the y scramble's.
  Seeds seeds(uint32_t dim, bool two) const {
    const uint64_t a = mix64(key_ ^ (uint64_t{dim} * 0x9e3779b97f4a7c15ull));
    Seeds s{uint32_t(a), uint32_t(a >> 32), two ? uint32_t(mix64(a)) : 0u};
    // Indices beyond 2^32 fold their high bits into the shuffle, so very long
    // runs stay deterministic without repeating the low 2^32.
    if (index_ >> 32) s.shuffle ^= uint32_t(mix64(index_ >> 32));
    return s;
  }
  // The sample index under a nested uniform scramble (Owen scrambling of the
  // index), which permutes samples while keeping every power-of-two block.
  uint32_t shuffled_index(uint32_t seed) const {
    return sobol::reverse_bits(sobol::laine_karras_permutation(sobol::reverse_bits(uint32_t(index_)), seed));
  }
  // Past kSobolDimensions. mix64 is a bijection: distinct indices never collide
  // within a dimension.
  uint64_t hashed(uint32_t dim) const { return mix64(key_ ^ mix64(index_) ^ (uint64_t{dim} * 0x9e3779b97f4a7c15ull)); }

  uint64_t key_;    // hash of (seed, stream, key)
  uint64_t index_;  // sample index
  uint32_t dim_ = 0;
};

// The camera stream of sample `sample` of a pixel. Samples are dealt to
// kReplicas independent replicas (snell/tile_buffer.h): sample i is sample
// i / kReplicas of replica i % kReplicas, whose scramble is seeded by (seed,
// pixel, replica). Every replica is then a full Owen-scrambled Sobol prefix at
// any spp, and their spread is an honest estimate of the error (randomised
// QMC); a function of (seed, pixel, sample) only, so images stay the same over
// threads, tiles, workers and batch boundaries.
inline uint64_t replica_key(uint64_t pixel_key, uint32_t replica) { return hash_combine(pixel_key, replica); }
// Sample `index` of a pixel's replica `replica`.
inline Sampler replica_sampler(uint64_t seed, uint64_t pixel, uint32_t replica, uint64_t index) {
  const uint64_t pixel_key = Sampler(seed, Stream::Camera, pixel, 0).scramble_key();
  return Sampler::resume(replica_key(pixel_key, replica), index, 0);
}
inline Sampler camera_sampler(uint64_t seed, uint64_t pixel, uint64_t sample) {
  return replica_sampler(seed, pixel, replica_of(sample), sample / kReplicas);
}

// Exposed for tests: the building blocks of the sequence.
uint32_t sobol_2d_component(uint32_t index, int axis);
uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed);

}  // namespace snell
