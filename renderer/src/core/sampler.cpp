#include "core/sampler.h"

namespace snell {

uint32_t nested_uniform_scramble(uint32_t x, uint32_t seed) {
  return sobol::reverse_bits(sobol::laine_karras_permutation(sobol::reverse_bits(x), seed));
}

uint32_t sobol_2d_component(uint32_t index, int axis) {
  return axis == 0 ? sobol::reverse_bits(index) : sobol::dim2(index);
}

}  // namespace snell
