#include "integrators/photon_kernel.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace snell {
namespace {

// A surface a probe along the query's surface stops at: an interface or
// mirror, or a surface facing away from the query's (a wall at a corner).
bool is_barrier(const Scene& scene, const SurfaceHit& h, Vec3 n, float normal_cos) {
  return scene.material_of(h).is_specular() || std::fabs(dot(h.ng, n)) < normal_cos;
}

// Whether p, a point of the query's tangent plane, lies on the query's own
// quad or triangle (flat, so the plane is theirs): the surface is there, and
// no ray need say so.
bool on_own_primitive(const Scene& scene, const SurfaceHit& hit, Vec3 p) {
  Vec3 corner, u, v;
  if (hit.type == GeometryType::Quads) {
    const QuadData& q = scene.quad(hit.prim);
    corner = q.corner, u = q.edge_u, v = q.edge_v;
  } else if (hit.type == GeometryType::Triangles) {
    Vec3 p1, p2;
    scene.triangle(hit.prim, &corner, &p1, &p2);
    u = p1 - corner, v = p2 - corner;
  } else {
    return false;
  }
  // p - corner = a u + b v, by the normal equations of the 2 x 2 system.
  const Vec3 d = p - corner;
  const float uu = dot(u, u), uv = dot(u, v), vv = dot(v, v), du = dot(d, u), dv = dot(d, v);
  const float det = uu * vv - uv * uv;
  if (!(det > 0)) return false;
  const float a = (du * vv - dv * uv) / det, b = (dv * uu - du * uv) / det;
  if (hit.type == GeometryType::Quads) return a >= 0 && a <= 1 && b >= 0 && b <= 1;
  return a >= 0 && b >= 0 && a + b <= 1;
}

// Whether the query's surface (a non-specular one facing like it) lies within
// `depth` below o.
bool surface_below(const Scene& scene, Vec3 o, Vec3 n, float depth, float normal_cos, uint32_t& rays) {
  ++rays;
  SurfaceHit h;
  if (!scene.intersect({o, -n, depth}, &h)) return false;
  return !scene.material_of(h).is_specular() && std::fabs(dot(h.ng, n)) >= normal_cos;
}

// Probe j's direction in the tangent plane, in (frame.s, frame.t) coordinates.
void probe_direction(float rotation, int j, float* x, float* y) {
  const float angle = 2.0f * kPi * (float(j) + rotation) / float(kSupportProbes);
  *x = std::cos(angle);
  *y = std::sin(angle);
}

// The ends of probes j and j + 1, at radius 1.
struct Chord {
  float ax, ay, bx, by;
  bool arc;  // both reach 1: the wedge is a circular sector
};
Chord chord(const KernelSupport& s, int j) {
  const int k = (j + 1) % kSupportProbes;
  Chord c;
  probe_direction(s.rotation, j, &c.ax, &c.ay);
  probe_direction(s.rotation, k, &c.bx, &c.by);
  c.arc = s.reach[j] >= 1 && s.reach[k] >= 1;
  c.ax *= s.reach[j], c.ay *= s.reach[j], c.bx *= s.reach[k], c.by *= s.reach[k];
  return c;
}

// The kernel's mass, of 1, over the wedge between probes j and j + 1: a
// circular sector, or the triangle (0, a, b), over which the Epanechnikov
// kernel 2 / pi (1 - |x|^2) integrates to 2 / pi (A - A / 6 (a.a + b.b + a.b))
// (the second moment of a triangle with a vertex at the origin).
float wedge_mass(const KernelSupport& s, int j) {
  const Chord c = chord(s, j);
  if (c.arc) return 1.0f / float(kSupportProbes);
  const float area = 0.5f * (c.ax * c.by - c.ay * c.bx);
  const float moment = area / 6.0f * (c.ax * c.ax + c.ay * c.ay + c.bx * c.bx + c.by * c.by + c.ax * c.bx + c.ay * c.by);
  return 2.0f / kPi * (area - moment);
}

// Whether a photon at offset d with normal n_photon lies on the query's
// surface (normal n_query): photon_kernel.h, kPhotonPlaneSlack.
bool on_query_surface(Vec3 d, Vec3 n_photon, Vec3 n_query, float slack) {
  const Vec3 sum = n_photon + n_query;  // |sum| > 1.9 after the normal filter
  const float half_angle_sin = 0.5f * length(n_photon - n_query);
  return std::fabs(dot(d, sum)) <= (half_angle_sin + slack) * length(d) * length(sum);
}

struct Candidate {
  Vec3 d;     // photon position relative to the query
  float w;    // kernel weight, 1 - d^2 / r^2
  Rgb value;  // its contribution before the kernel weight
};

}  // namespace

bool KernelSupport::contains(Vec3 d, float radius) const {
  if (full) return true;
  const float x = dot(d, frame.s) / radius, y = dot(d, frame.t) / radius;
  const float turns = std::atan2(y, x) * (0.5f / kPi);  // [-1/2, 1/2]
  int j = int(std::floor(turns * float(kSupportProbes) - rotation)) % kSupportProbes;
  if (j < 0) j += kSupportProbes;
  const Chord c = chord(*this, j);
  if (c.arc) return true;  // the ball bounds it already
  // On the query's side of the chord from probe j's end to probe j + 1's.
  return (c.bx - c.ax) * (y - c.ay) - (c.by - c.ay) * (x - c.ax) >= 0;
}

KernelSupport kernel_support(const Scene& scene, const SurfaceHit& hit, Vec3 n, float radius, float rotation,
                             float normal_cos, float lift) {
  KernelSupport s;
  s.frame = Frame(n);
  s.rotation = rotation;
  const Vec3 o = offset_ray_origin(hit.p, hit.p_error, hit.ng, n) + n * (lift * radius);
  const float depth = (1.0f + lift) * radius;
  // The first probe down looks just short of the reach, not at the wall's foot.
  const float short_of_end = 1.0f - std::ldexp(1.0f, -(kEdgeBisections + 1));
  for (int j = 0; j < kSupportProbes; ++j) {
    float x, y;
    probe_direction(rotation, j, &x, &y);
    const Vec3 t = s.frame.s * x + s.frame.t * y;
    s.reach[j] = 1;
    // Along the surface to the first wall or interface. A surface facing like
    // the query's is the query's own curving up: it continues, as far as r.
    ++s.rays;
    SurfaceHit h;
    const bool met = scene.intersect({o, t, radius}, &h);
    if (met && !is_barrier(scene, h, n, normal_cos)) continue;
    float reach = met ? h.t : radius;
    // Down onto the surface just short of there; if it is missing, the
    // surface ended before: bisect for its free edge, keeping the last point
    // found on the surface (to reach / 2^kEdgeBisections), so that the support
    // never takes in bare space, only leaves a sliver of surface out.
    const auto present = [&](float at) {
      return on_own_primitive(scene, hit, hit.p + t * at) || surface_below(scene, o + t * at, n, depth, normal_cos, s.rays);
    };
    const float end = reach * short_of_end;
    if (!present(end)) {
      float lo = 0, hi = end;
      for (int b = 0; b < kEdgeBisections; ++b) {
        const float mid = 0.5f * (lo + hi);
        (present(mid) ? lo : hi) = mid;
      }
      reach = lo;
    }
    s.reach[j] = std::min(1.0f, reach / radius);
    if (s.reach[j] < 1) s.full = false;
  }
  if (!s.full) {
    s.coverage = 0;
    for (int j = 0; j < kSupportProbes; ++j) s.coverage += wedge_mass(s, j);
  }
  return s;
}

Rgb photon_density_estimate(const SurfaceHit& hit, const ShadingPoint& sp, const Material& material,
                            const PhotonMap& map, float radius, const GatherOptions& options, Counters* counters) {
  const Vec3 n_side = sp.front ? hit.ng : -hit.ng;
  const float inv_r2 = 1.0f / (radius * radius);
  // Photons found are kept until the support is known, which takes rays:
  // a lookup that finds none traces none.
  thread_local std::vector<Candidate> found;
  found.clear();
  map.for_each_within(hit.p, radius, [&](const Photon& photon, float d2) {
    if (dot(photon.n, n_side) < options.normal_cos) return;
    if (photon.depth > options.max_photon_depth) return;
    if (!on_query_surface(photon.p - hit.p, photon.n, n_side, options.plane_slack)) return;
    const Vec3 wi = sp.frame.to_local(photon.wi);
    const Rgb f = material.eval(sp.wo, wi);
    if (f.is_black()) return;
    // Photon density is per geometric area; shading normals see |wi.ns| / |wi.ng| of it.
    const float cos_g = abs_dot(photon.wi, hit.ng);
    if (!(cos_g > 0)) return;
    found.push_back({photon.p - hit.p, 1.0f - d2 * inv_r2, f * photon.flux * (abs_cos_theta(wi) / cos_g)});
  });
  if (found.empty()) return {};
  Rgb sum;
  float coverage = 1;
  if (options.support) {
    const KernelSupport s = kernel_support(*options.support, hit, n_side, radius, options.rotation, options.normal_cos);
    if (counters) counters->rays += s.rays;
    coverage = std::max(s.coverage, kMinCoverage);
    for (const Candidate& c : found)
      if (s.contains(c.d, radius)) sum += c.value * c.w;
  } else {
    for (const Candidate& c : found) sum += c.value * c.w;
  }
  return sum * (2.0f * inv_r2 / (kPi * float(map.emitted()) * coverage));
}

}  // namespace snell
