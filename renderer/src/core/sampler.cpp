#include "core/sampler.h"

#include <algorithm>

namespace snell {
namespace {

uint32_t reverse_bits(uint32_t v) {
  v = ((v >> 1) & 0x55555555u) | ((v & 0x55555555u) << 1);
  v = ((v >> 2) & 0x33333333u) | ((v & 0x33333333u) << 2);
  v = ((v >> 4) & 0x0F0F0F0Fu) | ((v & 0x0F0F0F0Fu) << 4);
  v = ((v >> 8) & 0x00FF00FFu) | ((v & 0x00FF00FFu) << 8);
  return (v >> 16) | (v << 16);
}

// Burley's improved Laine-Karras hash: an Owen scramble in reversed bit order.
uint32_t laine_karras_permutation(uint32_t x, uint32_t seed) {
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
struct SobolDim2 {
  uint32_t by_byte[4][256];
  constexpr SobolDim2() : by_byte() {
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
constexpr SobolDim2 kSobolDim2;

inline uint32_t scramble(uint32_t x, uint32_t seed) {
  return reverse_bits(laine_karras_permutation(reverse_bits(x), seed));
}

float to_unit_float(uint32_t bits) {
  // 24 bits fill a float's mantissa exactly; the result is always < 1.
  return static_cast<float>(bits >> 8) * 0x1p-24f;
}

}  // namespace

uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed) { return scramble(x, seed); }

uint32_t sobol_2d_component(uint32_t index, int axis) {
  if (axis == 0) return reverse_bits(index);
  return kSobolDim2.by_byte[0][index & 0xFF] ^ kSobolDim2.by_byte[1][(index >> 8) & 0xFF] ^
         kSobolDim2.by_byte[2][(index >> 16) & 0xFF] ^ kSobolDim2.by_byte[3][index >> 24];
}

Sampler::Sampler(uint64_t seed, Stream stream, uint64_t key, uint64_t index)
    : key_(hash_combine(hash_combine(seed, static_cast<uint64_t>(stream)), key)), index_(index) {}

Sampler Sampler::at_index(uint64_t index) const { return Sampler(key_, index, dim_); }

// Seeds of a dimension: one 64-bit mix gives the index shuffle's and the x
// scramble's, a second the y scramble's.
Sampler::Seeds Sampler::seeds(uint32_t dim, bool two) const {
  const uint64_t a = mix64(key_ ^ (uint64_t{dim} * 0x9e3779b97f4a7c15ull));
  Seeds s{uint32_t(a), uint32_t(a >> 32), two ? uint32_t(mix64(a)) : 0u};
  // Indices beyond 2^32 fold their high bits into the shuffle, so very long
  // runs stay deterministic without repeating the low 2^32.
  if (index_ >> 32) s.shuffle ^= uint32_t(mix64(index_ >> 32));
  return s;
}

uint64_t Sampler::hashed(uint32_t dim) const {
  // mix64 is a bijection: distinct indices never collide within a dimension.
  return mix64(key_ ^ mix64(index_) ^ (uint64_t{dim} * 0x9e3779b97f4a7c15ull));
}

float Sampler::next_1d() {
  if (dim_ >= kSobolDimensions) return to_unit_float(uint32_t(hashed(dim_++)));
  const Seeds s = seeds(dim_++, false);
  const uint32_t i = scramble(uint32_t(index_), s.shuffle);
  return to_unit_float(scramble(reverse_bits(i), s.x));
}

Vec2f Sampler::next_2d() {
  if (dim_ >= kSobolDimensions) {
    const uint64_t h = hashed(dim_);
    dim_ += 2;
    return {to_unit_float(uint32_t(h)), to_unit_float(uint32_t(h >> 32))};
  }
  const Seeds s = seeds(dim_, true);
  dim_ += 2;
  const uint32_t i = scramble(uint32_t(index_), s.shuffle);
  return {to_unit_float(scramble(reverse_bits(i), s.x)), to_unit_float(scramble(sobol_2d_component(i, 1), s.y))};
}

}  // namespace snell
