// The photon mapper's density estimate at one point: which photons count,
// with what weight, and over how much of the kernel's disc.
#pragma once

#include <cstdint>

#include "core/math.h"
#include "integrators/common.h"
#include "integrators/photon_map.h"

namespace snell {

// Photons count toward a point only when their surface faces within this
// cosine of the point's: photons on a perpendicular wall of a corner, or on
// the far side of a thin wall, are not light arriving at the point.
inline constexpr float kPhotonNormalCos = 0.8f;

// Photons count toward a point only when they lie on its surface, not on
// another one close behind or in front of it and facing the same way (a
// panel 0.01 in front of a two-sided emitter borrowed the photons on the
// emitter's face; a poster on a wall, a shelf above a floor). The test is
// scale-free: with d the photon's offset and b the bisector of the two
// normals, |d.b| <= (sin(theta / 2) + kPhotonPlaneSlack) |d|, theta the
// angle between the normals. On a sphere or cylinder the chord between two
// points is perpendicular to the bisector of their normals (d.b = 0 for any
// curvature); across an edge of two facets theta apart |d.b| <= sin(theta/2)
// |d|; the slack covers the facets of a tessellated surface, whose points lie
// off the smooth surface their normals describe. A parallel surface a gap g
// away counts only beyond g / kPhotonPlaneSlack of the query, so once the
// radius is under 10 g it counts not at all (test_photon_kernel:
// ParallelSurfaceBehindDoesNotCount shows the slack's size).
inline constexpr float kPhotonPlaneSlack = 0.1f;

// The kernel's support: the part of the disc of radius r around the query
// that is the query's own surface, reachable along it. Probes in
// kSupportProbes directions (rotated at random per lookup) find how far the
// surface reaches: one along it to the first wall or interface, one down onto
// it short of there, and kEdgeBisections more to find a free edge (the rim of
// a wall). The support is the star polygon through the probes' ends, with arcs
// where two neighbours both reach r; photons count only inside it, and the
// estimate is divided by the kernel's mass over it, so a surface of even
// density reads the same up to its edges. Straight edges are exact.
inline constexpr int kSupportProbes = 8;
inline constexpr int kEdgeBisections = 4;
// Probes along the surface run this far above it (of r), so that a junction
// modelled with a small gap (a wall or block a hair above the floor, a water
// plane stopping short of the wall) still stops them; a wall lower than this
// does not, and the kernel then treats both levels as one surface, as before.
inline constexpr float kProbeLift = 0.25f;
// The smallest coverage divided by: below it the estimate keeps its deficit
// rather than amplify a handful of photons (the tip of a thin wedge).
inline constexpr float kMinCoverage = 0.1f;

struct KernelSupport {
  Frame frame;            // frame.n: the query's geometric normal on its side
  float rotation = 0;     // probe j points at turn (j + rotation) / kSupportProbes
  float reach[kSupportProbes];  // how far the surface reaches along probe j, of r
  bool full = true;       // every probe reaches r: the whole disc
  float coverage = 1;     // the kernel's mass over the support, of 1
  uint32_t rays = 0;      // probe rays traced
  // Whether a point at d from the query (world, relative) lies in the support.
  bool contains(Vec3 d, float radius) const;
};

// Options of one lookup; the defaults are the plain kernel over the whole ball.
struct GatherOptions {
  float normal_cos = kPhotonNormalCos;
  float plane_slack = kPhotonPlaneSlack;
  uint32_t max_photon_depth = UINT32_MAX;  // photons of more segments do not count (path length)
  const Scene* support = nullptr;          // restrict and normalise the kernel to its support in this scene
  float rotation = 0;                      // u in [0, 1): the probes' rotation, drawn per lookup
};

KernelSupport kernel_support(const Scene& scene, const SurfaceHit& hit, Vec3 n_side, float radius, float rotation,
                             float normal_cos = kPhotonNormalCos, float lift = kProbeLift);

// Radiance toward sp.wo from the photons within `radius` of hit, with the
// Epanechnikov kernel 2 / (pi r^2) (1 - d^2 / r^2).
Rgb photon_density_estimate(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                            const PhotonMap& map, float radius, const GatherOptions& options = {},
                            Counters* counters = nullptr);

}  // namespace snell
