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
// v_0 = 1 << 31, v_k = v_{k-1} ^ (v_{k-1} >> 1).
struct SobolDim2 {
  uint32_t v[32];
  constexpr SobolDim2() : v() {
    v[0] = 1u << 31;
    for (int k = 1; k < 32; ++k) v[k] = v[k - 1] ^ (v[k - 1] >> 1);
  }
};
constexpr SobolDim2 kSobolDim2;

float to_unit_float(uint32_t bits) {
  // 24 bits fill a float's mantissa exactly; the result is always < 1.
  return static_cast<float>(bits >> 8) * 0x1p-24f;
}

}  // namespace

uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed) {
  return reverse_bits(laine_karras_permutation(reverse_bits(x), seed));
}

uint32_t sobol_2d_component(uint32_t index, int axis) {
  if (axis == 0) return reverse_bits(index);
  uint32_t x = 0;
  for (int bit = 0; index != 0; ++bit, index >>= 1)
    if (index & 1u) x ^= kSobolDim2.v[bit];
  return x;
}

Sampler::Sampler(uint64_t seed, Stream stream, uint64_t key, uint64_t index)
    : key_(hash_combine(hash_combine(seed, static_cast<uint64_t>(stream)), key)), index_(index) {}

Sampler Sampler::at_index(uint64_t index) const { return Sampler(key_, index, dim_); }

uint32_t Sampler::scramble_seed(uint32_t dim, uint32_t axis) const {
  return static_cast<uint32_t>(hash_combine(key_, (uint64_t{dim} << 2) | axis));
}

uint32_t Sampler::shuffled_index(uint32_t dim) const {
  // Indices beyond 2^32 fold their high bits into the scramble, so very long
  // runs stay deterministic without repeating the low 2^32.
  const uint32_t high = static_cast<uint32_t>(index_ >> 32);
  const uint32_t seed = scramble_seed(dim, 3) ^ static_cast<uint32_t>(mix64(high));
  return nested_uniform_scramble(static_cast<uint32_t>(index_), seed);
}

float Sampler::next_1d() {
  const uint32_t dim = dim_++;
  const uint32_t i = shuffled_index(dim);
  return to_unit_float(nested_uniform_scramble(sobol_2d_component(i, 0), scramble_seed(dim, 0)));
}

Vec2f Sampler::next_2d() {
  const uint32_t dim = dim_;
  dim_ += 2;
  const uint32_t i = shuffled_index(dim);
  return {to_unit_float(nested_uniform_scramble(sobol_2d_component(i, 0), scramble_seed(dim, 0))),
          to_unit_float(nested_uniform_scramble(sobol_2d_component(i, 1), scramble_seed(dim, 1)))};
}

}  // namespace snell
