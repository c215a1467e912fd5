// The batched path tracer's vector kernels: the per-lane steps of a bounce,
// written once with Google Highway and compiled for every x86 target
// (AVX-512, AVX2, SSE4 and a portable fallback). The widest target the CPU
// supports is picked at run time, so one binary runs on every worker.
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
// results do not depend on the target, nor on the batch's other lanes. The
// scalar code stays the definition; the kernels are checked against it.
//
// Lists of lanes (`list`, `n` entries) must be readable to a whole vector past
// their end: pad_list fills the tail with the batch's scratch lane, which the
// kernels may write freely.
#pragma once

#include <cstdint>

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

// Fill list[n .. n + vector) with `scratch`.
void pad_list(uint32_t* list, uint32_t n, uint32_t scratch);

// Camera rays of lanes [first, first + n): jitter from the lane's sampler.
void kernel_camera_rays(const Camera& camera, PathLanes& lanes, uint32_t first, uint32_t n);
// The surface hit of lanes [0, n) whose ray hit a primitive (Scene::hit_along).
void kernel_resolve_hits(const KernelScene& scene, PathLanes& lanes, uint32_t n);
// Listed lanes past their first bounce whose ray hit a surface: emission there,
// MIS-weighted, and Russian roulette; ended[e] = 1 where the path ends.
void kernel_bounce_hits(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                        const uint32_t* list, uint32_t n, uint32_t* ended);
// Listed lanes at a diffuse vertex of a scene with a single quad light:
// next-event estimation (shadow rays appended to `shadows`, their value in
// lanes.nee) and a cosine-weighted BSDF sample; ended[e] = 1 where the path ends.
void kernel_shade_diffuse(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                          const uint32_t* list, uint32_t n, ShadowSink& shadows, uint32_t* ended);
// Listed lanes at a smooth conductor or dielectric past the first bounce: one
// branch, chosen by Russian roulette on Fresnel.
void kernel_shade_specular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                           const uint32_t* list, uint32_t n, uint32_t* ended);

// The target the kernels dispatch to now ("AVX3", "AVX2", "SSE4", "EMU128", ...).
const char* kernel_target();

}  // namespace snell
