// Surface hits and the rays spawned from them.
//
// Self-intersection is avoided without an absolute epsilon: every hit point
// carries a bound on its floating-point error (pbrt-v4 §6.8), and a new ray
// starts just outside it, pushed along the geometric normal and rounded away
// from the surface. The offset therefore scales with the scene, which is what
// keeps a scene scaled by 1e-3 or 1e4 rendering the same image.
//
// Unlike pbrt we do not intersect rays ourselves: Embree does, in float,
// relative to the ray origin, so its error in the signed distance to the
// plane grows with the primitive's vertex coordinates on every axis, not only
// along the normal. A floor at y = 0 has an exact y, but Embree can still
// report it at t = 0 from a point on it. The bound is therefore taken over the
// vertices' magnitudes and applied in full along the normal (tests/renderer/
// test_offsets.cpp shows both halves: the pbrt projection alone self-hits).
#pragma once

#include <cstdint>

#include "core/math.h"
#include "embree/bvh.h"

namespace snell {

struct Ray {
  Vec3 o, d;
  float t_far = kInf;
};

struct SurfaceHit {
  Vec3 p;        // position
  Vec3 p_error;  // absolute error bound of p, per axis
  Vec3 ng;       // unit geometric normal on the front side
  Vec3 ns;       // unit shading normal, in ng's hemisphere
  float t = 0;
  uint32_t shape = 0;
  uint32_t prim = 0;
  GeometryType type = GeometryType::Triangles;
};

// Push p off the surface to the side of w, beyond its error box. `scale` is 1
// in the renderer; tests vary it to show the bound is what prevents self-hits.
inline Vec3 offset_ray_origin(Vec3 p, Vec3 p_error, Vec3 n, Vec3 w, float scale = 1.0f) {
  const float m = max_component(p_error);
  const float d = m * (std::fabs(n.x) + std::fabs(n.y) + std::fabs(n.z)) * scale;
  Vec3 offset = n * d;
  if (dot(w, n) < 0) offset = -offset;
  Vec3 po = p + offset;
  for (int i = 0; i < 3; ++i) {
    if (offset[i] > 0) po[i] = next_float_up(po[i]);
    else if (offset[i] < 0) po[i] = next_float_down(po[i]);
  }
  return po;
}

inline Ray spawn_ray(const SurfaceHit& h, Vec3 dir) { return {offset_ray_origin(h.p, h.p_error, h.ng, dir), dir, kInf}; }

// A shadow ray from a hit to a point, t in [0, 1] along the unnormalised
// segment. A point on a light must itself be offset off the light's surface
// toward the hit (by its error bound, as above): the ray then ends before the
// light, and no further margin is needed (tests/renderer/test_offsets.cpp).
inline Ray spawn_shadow_ray(const SurfaceHit& from, Vec3 to) {
  const Vec3 o = offset_ray_origin(from.p, from.p_error, from.ng, to - from.p);
  return {o, to - o, 1.0f};
}

}  // namespace snell
