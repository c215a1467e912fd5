// Dividing the first bounce's ray budget between the branches of a dielectric.
//
// A camera path that meets a dielectric before its first diffuse or glossy
// bounce traces both branches. Its budget of `split` rays at that first bounce
// is shared in proportion to the branches' Fresnel shares, using one uniform
// number so the counts always add up to the budget: the reflected branch gets
// floor(B F + u) rays and the refracted one the rest. A branch whose expected
// count B s is below one is traced with probability B s and its weight is
// divided by that probability, which keeps the estimate unbiased. Under total
// internal reflection there is one branch, and it gets the whole budget.
#pragma once

#include <cstdint>

namespace snell {

struct BranchBudget {
  uint32_t rays = 0;         // rays at the first bounce; 0: the branch is not traced
  float weight_scale = 1.0f; // 1 / P(rays >= 1)
};

// shares: Fresnel shares of the n (1 or 2) branches, summing to 1.
void divide_split_budget(uint32_t budget, const float* shares, int n, float u, BranchBudget* out);

}  // namespace snell
