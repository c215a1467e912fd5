// The batched path tracer's vector kernels: the per-lane steps of a bounce,
// written once with Google Highway and compiled for every x86 target
// (AVX-512, AVX2, SSE4 and Highway's scalar fallback). The widest target the
// CPU supports is picked at run time, so one binary runs on every worker.
//
// Why Highway rather than function multiversioning: multiversioning compiles
// scalar code several times and hopes the compiler vectorises it, which it
// does not for loops with gathers, selects and early exits such as these;
// Highway states the vector operations, portably, and lets a test force each
// target (hwy::SetSupportedTargetsForTest), which is how tests show that the
// targets give the same bits (tests/renderer/test_path_kernels.cpp).
//
// Determinism across targets: each kernel performs, per lane, the IEEE
// operations of the scalar code it replaces, in the same order (core/simd-inl.h),
// with no fused multiply-add, approximation or reduction across lanes, so the
// results depend neither on the target nor on the batch's other lanes. The
// scalar code stays the definition (integrators/path_reference.cpp); tests
// compare the two bit for bit.
//
// Kernels run over lanes in one of two ways, chosen per call by occupancy:
// dense, every lane of [0, n) with the role in question, with whole-vector
// loads and masked stores; or listed, the lanes of a list, with gathers and
// scatters. Dense wastes the lanes of other roles, listed pays for the
// gathers; dense wins when at least half the lanes take part (path_batch.cpp).
#pragma once

#include <cstdint>
#include <vector>

#include "integrators/kernel_scene.h"
#include "integrators/path_lanes.h"
#include "scene/camera.h"

namespace snell {

struct PathSettings;

// Where shading kernels append shadow rays (a RayQueue's arrays).
struct ShadowSink {
  uint32_t* owner;
  float *ox, *oy, *oz, *dx, *dy, *dz, *t_far;
  size_t count;
};

// Lanes by role, as the hit kernel sorts them. Each array has room for the
// batch and one vector more (kernels append whole vectors).
struct LaneLists {
  uint32_t* scalar = nullptr;  // kRoleMiss and kRoleChain: for the scalar code
  uint32_t scalar_count = 0;
  uint32_t* diffuse = nullptr;
  uint32_t diffuse_count = 0;
  uint32_t* specular = nullptr;
  uint32_t specular_count = 0;
  uint32_t* glossy = nullptr;
  uint32_t glossy_count = 0;
  uint32_t* scalar_shade = nullptr;
  uint32_t scalar_shade_count = 0;
};

// Camera rays of lanes [first, first + n): jitter from the lane's sampler.
void kernel_camera_rays(const Camera& camera, PathLanes& lanes, uint32_t first, uint32_t n);
// Lanes [0, n) after their ray was traced: the surface hit (Scene::hit_along);
// past the first bounce, emission there MIS-weighted and Russian roulette;
// then each lane's role, and the lists.
void kernel_hits(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes, uint32_t n,
                 LaneLists& lists);
// Lanes at a diffuse (role kRoleDiffuse) or rough conductor (kRoleGlossy)
// vertex of a scene with a single quad light: next-event estimation (shadow
// rays appended to `shadows`, their value in lanes.nee) and a BSDF sample.
// Dense over the lanes of [0, dense_n) with that role when list is null.
void kernel_shade_nonspecular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes, LaneRole role,
                              const uint32_t* list, uint32_t count, uint32_t dense_n, ShadowSink& shadows);
// Listed lanes at a smooth conductor or dielectric past the first bounce: one
// branch, a dielectric's by Russian roulette on Fresnel.
void kernel_shade_specular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                           const uint32_t* list, uint32_t count);

// A RayQueue's sort: 9-bit keys (direction octant, 4^3 origin cells) of rays i < n.
struct RayArrays {
  const float *ox, *oy, *oz, *dx, *dy, *dz, *t_far;  // t_far may be null: infinite
};
void kernel_ray_keys(const RayArrays& rays, size_t n, Vec3 lo, float cells_per_unit, uint32_t* keys);
// out[j] = rays[order[j]] for j < n (t_far infinite where rays.t_far is null).
void kernel_gather_rays(const RayArrays& rays, const uint32_t* order, size_t n, float* const* out);

// The target the kernels dispatch to now ("AVX3", "AVX2", "SSE4", "SCALAR", ...).
const char* kernel_target();
// The targets compiled into the kernels that this CPU can run (Highway
// target bits), best first; tests force each with hwy::SetSupportedTargetsForTest.
std::vector<int64_t> kernel_targets();
// For tests: for each i < n, the sampler Sampler::resume(key[i], index[i],
// dim[i]) drawn once with next_1d (into u[i]) and, from the same state, once
// with next_2d (into x[i], y[i]), by the kernels' vector sampler.
void kernel_sampler_draws(const uint64_t* key, const uint64_t* index, const uint32_t* dim, size_t n, float* u,
                          float* x, float* y);

}  // namespace snell
