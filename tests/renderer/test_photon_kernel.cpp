// The photon density estimate at surface boundaries, on photon fields of
// known density: the plain kernel darkens by the part of its disc that falls
// off the surface (free edges, walls at a corner) and borrows across water
// lines; the kernel restricted to its support and renormalised does neither.
// Each constant of photon_kernel.h is shown at its size here.
#include <gtest/gtest.h>

#include <cmath>

#include "integrators/photon_kernel.h"
#include "support.h"

namespace snell::test {
namespace {

constexpr float kRadius = 0.05f;
constexpr float kSpacing = 0.001f;  // photon grid: 7850 photons in the disc
constexpr float kAlbedo = 0.5f;

// Radiance the estimate converges to: albedo / pi times the irradiance, which
// is 1 / spacing^2 for photons of flux 1 on a grid (emitted = 1).
double expected_radiance(double density_scale = 1) { return kAlbedo / kPi / (kSpacing * kSpacing) * density_scale; }

// The kernel's mass beyond a line at distance t (of r) from its centre:
// (8 / 3 pi) * integral_t^1 (1 - x^2)^(3/2) dx, by the midpoint rule.
double mass_beyond(double t) {
  if (t >= 1) return 0;
  const int n = 20000;
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    const double x = t + (1 - t) * (i + 0.5) / n;
    sum += std::pow(1 - x * x, 1.5);
  }
  return 8.0 / (3.0 * M_PI) * sum * (1 - t) / n;
}

// Photons of flux 1 on a regular grid over a rectangle of a plane, arriving
// along `from` (unit, toward where they came from), stored with normal n.
std::vector<Photon> grid(Vec3 origin, Vec3 u, Vec3 v, int nu, int nv, Vec3 n, Vec3 from, float flux = 1) {
  std::vector<Photon> photons;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j)
      photons.push_back({origin + u * ((i + 0.5f) * kSpacing) + v * ((j + 0.5f) * kSpacing), from, n, Rgb(flux)});
  return photons;
}

struct Query {
  SurfaceHit hit;
  ShadingPoint sp;
};
Query query(const Scene& scene, Vec3 from, Vec3 dir) {
  Query q;
  EXPECT_TRUE(scene.intersect({from, dir, kInf}, &q.hit));
  q.sp = shading_point(q.hit, -dir);
  return q;
}

double estimate(const Scene& scene, const PhotonMap& map, const Query& q, bool support, float rotation = 0.3f) {
  GatherOptions o;
  if (support) o.support = &scene, o.rotation = rotation;
  return photon_density_estimate(q.hit, q.sp, scene.material_of(q.hit), map, kRadius, o).r;
}

const char* kDiffuse = R"("material": {"diffuse": {"reflectance": [0.5, 0.5, 0.5]}})";

// A floor x in [-1, 0] that ends at x = 0: with a wall there (a concave
// corner) or with nothing beyond (a free edge, the rim of a pool wall).
std::shared_ptr<const Scene> floor_scene(bool wall) {
  std::string json = std::string(R"({"shapes": [{"quad": {"corner": [-1, 0, 1], "edge_u": [1, 0, 0], "edge_v": [0, 0, -2]}, )") +
                     kDiffuse + "}";
  if (wall)
    json += std::string(R"(, {"quad": {"corner": [0, 0, -1], "edge_u": [0, 1, 0], "edge_v": [0, 0, 2]}, )") + kDiffuse +
            "}";
  return build(scene_from_json(json + "]}"));
}

// Photons over the floor's x in [-0.2, 0], from above.
std::unique_ptr<PhotonMap> floor_photons() {
  const int n = int(std::lround(0.2f / kSpacing));
  return PhotonMap::from_photons(
      grid({-0.2f, 0, -0.1f}, {1, 0, 0}, {0, 0, 1}, n, n, {0, 1, 0}, normalize(Vec3{0.2f, 1, 0.1f})), 1);
}

void expect_edge_compensated(bool wall) {
  auto scene = floor_scene(wall);
  auto map = floor_photons();
  const double want = expected_radiance();
  for (double t : {0.02, 0.25, 0.5, 0.75, 1.5}) {
    const Query q = query(*scene, {float(-t * kRadius), 1, 0.013f}, {0, -1, 0});
    const double plain = estimate(*scene, *map, q, false);
    // The grid discretises the kernel: well under 1%.
    EXPECT_NEAR(plain / want, 1 - mass_beyond(t), 0.01) << "plain kernel, t " << t;
    for (float rotation : {0.0f, 0.37f, 0.81f}) {
      const double compensated = estimate(*scene, *map, q, true, rotation);
      std::printf("%s, %.2f r from the edge: plain %.4f, restricted %.4f of the truth (rotation %.2f)\n",
                  wall ? "corner" : "free edge", t, plain / want, compensated / want, rotation);
      EXPECT_NEAR(compensated / want, 1.0, 0.015) << "t " << t << " rotation " << rotation;
    }
  }
}

TEST(PhotonKernel, ConcaveCornerIsCompensated) { expect_edge_compensated(true); }
TEST(PhotonKernel, FreeEdgeIsCompensated) { expect_edge_compensated(false); }

// A wall crossed by a water surface at y = 1, lit 4x more above the water
// than below: below the line, the plain kernel borrows the light above it;
// the restricted kernel stops at the water, on both sides.
TEST(PhotonKernel, WaterLineIsABarrier) {
  auto scene = build(scene_from_json(std::string(R"({"shapes": [
      {"quad": {"corner": [-1, 0, 0], "edge_u": [2, 0, 0], "edge_v": [0, 2, 0]}, )") + kDiffuse + R"(},
      {"quad": {"corner": [-1, 1, 0], "edge_u": [0, 0, 1], "edge_v": [2, 0, 0]}, "material": {"dielectric": {"ior": 1.33}}}]})"));
  const int n = int(std::lround(0.2f / kSpacing));
  const Vec3 from = normalize(Vec3{0.1f, 0.3f, 1});
  auto photons = grid({-0.1f, 0.8f, 0}, {1, 0, 0}, {0, 1, 0}, n, n, {0, 0, 1}, from);
  for (auto& p : grid({-0.1f, 1.0f, 0}, {1, 0, 0}, {0, 1, 0}, n, n, {0, 0, 1}, from, 4)) photons.push_back(p);
  auto map = PhotonMap::from_photons(photons, 1);
  for (double t : {0.1, 0.5}) {
    for (int side : {-1, 1}) {
      const float y = 1.0f + float(side * t * kRadius);
      const Query q = query(*scene, {0.011f, y, 1}, {0, 0, -1});
      const double want = expected_radiance(side > 0 ? 4 : 1);
      const double plain = estimate(*scene, *map, q, false), restricted = estimate(*scene, *map, q, true);
      std::printf("%s the water line by %.1f r: plain %.3f, restricted %.4f of the truth\n",
                  side > 0 ? "above" : "below", t, plain / want, restricted / want);
      EXPECT_NEAR(restricted / want, 1.0, 0.015);
      // What the plain kernel borrows: mass_beyond(t) of the other side's density.
      const double other = side > 0 ? 0.25 : 4.0;
      EXPECT_NEAR(plain / want, 1 - mass_beyond(t) + other * mass_beyond(t), 0.01);
    }
  }
}

// The corner of a block's top face (two free edges): the support is a
// quarter disc less the slivers its chords cut off; the estimate is exact.
TEST(PhotonKernel, ConvexCornerIsCompensated) {
  auto scene = build(scene_from_json(std::string(R"({"shapes": [{"quad": {"corner": [-1, 0, 0], "edge_u": [1, 0, 0], "edge_v": [0, 0, -1]}, )") +
                                     kDiffuse + "}]}"));
  const int n = int(std::lround(0.1f / kSpacing));
  auto map = PhotonMap::from_photons(grid({-0.1f, 0, -0.1f}, {1, 0, 0}, {0, 0, 1}, n, n, {0, 1, 0}, {0, 1, 0}), 1);
  const Query q = query(*scene, {-0.001f, 1, -0.001f}, {0, -1, 0});
  // The plain kernel keeps what lies on the face: a quarter disc 0.02 r in from both edges.
  const double on_face = (1 - mass_beyond(0.02)) * (1 - mass_beyond(0.02));
  EXPECT_NEAR(estimate(*scene, *map, q, false) / expected_radiance(), on_face, 0.02);
  for (float rotation : {0.0f, 0.3f, 0.55f}) {
    const KernelSupport s = kernel_support(*scene, q.hit, {0, 1, 0}, kRadius, rotation);
    const double ratio = estimate(*scene, *map, q, true, rotation) / expected_radiance();
    std::printf("corner, rotation %.2f: support mass %.3f of the face's %.3f, %u probe rays, estimate %.4f\n",
                rotation, s.coverage, on_face, s.rays, ratio);
    EXPECT_NEAR(ratio, 1.0, 0.02);
    EXPECT_GT(s.coverage, 0.4 * on_face);  // what the chords cost in photons, not in bias
  }
}

// kEdgeBisections: a free edge is found to within r / 2^kEdgeBisections,
// from the surface's side (the support never takes in bare space): every
// probe's reach against the exact distance to the edge along it.
TEST(PhotonKernel, EdgeReachResolution) {
  auto scene = floor_scene(false);
  const float d = 0.4f * kRadius;
  const Query q = query(*scene, {-d, 1, 0}, {0, -1, 0});
  const float resolution = kRadius * std::ldexp(1.0f, -kEdgeBisections);
  for (float rotation : {0.0f, 0.21f, 0.5f}) {
    const KernelSupport s = kernel_support(*scene, q.hit, {0, 1, 0}, kRadius, rotation);
    for (int j = 0; j < kSupportProbes; ++j) {
      const float angle = 2 * kPi * (j + rotation) / kSupportProbes;
      const Vec3 t = s.frame.s * std::cos(angle) + s.frame.t * std::sin(angle);
      const float exact = t.x > 0 ? std::min(kRadius, d / t.x) : kRadius;  // the edge is at x = 0
      const float reach = s.reach[j] * kRadius;
      if (exact < kRadius) {
        EXPECT_LE(reach, exact * 1.0001f) << "probe " << j << " rotation " << rotation;
        EXPECT_GT(reach, exact - resolution) << "probe " << j << " rotation " << rotation;
      } else {
        EXPECT_EQ(s.reach[j], 1.0f) << "probe " << j << " rotation " << rotation;
      }
    }
    // Probes: 8 along the surface, 8 down, 4 bisections for each probe cut by the edge.
    EXPECT_LE(s.rays, uint32_t(kSupportProbes * (2 + kEdgeBisections)));
  }
}

// kSupportProbes: the support's chords cut slivers off the surface, photons
// that then do not count (variance, not bias: the estimate divides by the
// support's own mass). With 8 probes, a lookup next to a straight edge keeps
// most of the surface's kernel mass, averaged over its random rotation.
TEST(PhotonKernel, SupportKeepsMostOfTheSurface) {
  auto scene = floor_scene(false);
  for (double t : {0.1, 0.5, 0.9}) {
    const Query q = query(*scene, {float(-t * kRadius), 1, 0}, {0, -1, 0});
    const double surface = 1 - mass_beyond(t);
    double mean = 0, worst = 1;
    const int n = 64;
    for (int i = 0; i < n; ++i) {
      const double kept = kernel_support(*scene, q.hit, {0, 1, 0}, kRadius, (i + 0.5f) / n).coverage / surface;
      // A probe that finds the surface 31/32 of the way out takes the rest on
      // trust: an edge in that last stretch costs the rim's little weight.
      EXPECT_LE(kept, 1.005) << "the support reaches off the surface";
      mean += kept / n;
      worst = std::min(worst, kept);
    }
    std::printf("edge at %.1f r: the support keeps %.3f of the surface's kernel mass on average, %.3f at worst\n", t,
                mean, worst);
    EXPECT_GT(mean, t < 0.3 ? 0.85 : 0.95);
  }
}

// kProbeLift: a wall whose foot stops 0.2 r short of the floor still closes
// the junction (probes run 0.25 r above the floor); one 0.3 r up does not.
// Inside a sphere as tight as the normal filter admits (radius r / 0.6) the
// probes meet the surface curving up, facing like the query's: no wall.
TEST(PhotonKernel, ProbeLiftClosesSmallGaps) {
  for (double gap : {0.2, 0.3}) {
    const std::string json = std::string(R"({"shapes": [{"quad": {"corner": [-1, 0, 1], "edge_u": [2, 0, 0], "edge_v": [0, 0, -2]}, )") +
                             kDiffuse + R"(}, {"quad": {"corner": [0, )" + std::to_string(gap * kRadius) +
                             R"(, -1], "edge_u": [0, 1, 0], "edge_v": [0, 0, 2]}, )" + kDiffuse + "}]}";
    auto scene = build(scene_from_json(json));
    const Query q = query(*scene, {-0.5f * kRadius, 1, 0}, {0, -1, 0});
    const float c = kernel_support(*scene, q.hit, {0, 1, 0}, kRadius, 0.3f).coverage;
    std::printf("wall %.1f r above the floor, query 0.5 r from it: coverage %.3f (a wall there: %.3f)\n", gap, c,
                1 - mass_beyond(0.5));
    if (gap < kProbeLift) EXPECT_NEAR(c, 1 - mass_beyond(0.5), 0.04);
    else EXPECT_GT(c, 0.99f);
  }
  auto sphere = build(scene_from_json(R"({"shapes": [{"sphere": {"center": [0, 0, 0], "radius": )" +
                                      std::to_string(kRadius / 0.6f) + "}, " + kDiffuse + "}]}"));
  const Query inside = query(*sphere, {0, 0, 0}, {0, -1, 0});  // the inner surface, normal up
  const Query outside = query(*sphere, {0, 1, 0}, {0, -1, 0});
  const float concave = kernel_support(*sphere, inside.hit, {0, 1, 0}, kRadius, 0.3f).coverage;
  const float convex = kernel_support(*sphere, outside.hit, {0, 1, 0}, kRadius, 0.3f).coverage;
  std::printf("sphere of radius r / 0.6: coverage inside %.3f, outside %.3f\n", concave, convex);
  EXPECT_GT(concave, 0.99f);
  EXPECT_GT(convex, 0.99f);
}

// kMinCoverage: on a strip a fifth of r wide, the support covers under a
// tenth of the disc; the estimate divides by 0.1, keeping coverage / 0.1 of the
// strip's light rather than amplifying a handful of photons further.
TEST(PhotonKernel, ThinStripClampsTheCoverage) {
  const float w = 0.2f * kRadius;
  auto scene = build(scene_from_json(R"({"shapes": [{"quad": {"corner": [)" + std::to_string(-w / 2) +
                                     R"(, 0, 1], "edge_u": [)" + std::to_string(w) +
                                     R"(, 0, 0], "edge_v": [0, 0, -2]}, )" + kDiffuse + "}]}"));
  const int n = int(std::lround(0.2f / kSpacing));
  // A finer grid across the strip (64 columns), the same density per area.
  std::vector<Photon> photons;
  for (int i = 0; i < 64; ++i)
    for (int j = 0; j < n; ++j)
      photons.push_back({{-w / 2 + (i + 0.5f) * w / 64, 0, -0.1f + (j + 0.5f) * kSpacing}, {0, 1, 0}, {0, 1, 0},
                         Rgb(w / 64 / kSpacing)});
  auto map = PhotonMap::from_photons(photons, 1);
  const Query q = query(*scene, {0, 1, 0.003f}, {0, -1, 0});
  int clamped = 0;
  for (float rotation : {0.0f, 0.2f, 0.4f, 0.6f, 0.8f}) {
    const KernelSupport s = kernel_support(*scene, q.hit, {0, 1, 0}, kRadius, rotation);
    const double ratio = estimate(*scene, *map, q, true, rotation) / expected_radiance();
    std::printf("strip 0.2 r wide, rotation %.1f: coverage %.3f, estimate %.3f of the truth\n", rotation, s.coverage,
                ratio);
    EXPECT_NEAR(ratio, std::min(1.0f, s.coverage / kMinCoverage), 0.02);
    clamped += s.coverage < kMinCoverage;
  }
  EXPECT_GT(clamped, 0) << "the strip should be narrow enough to reach the clamp";
}

// kPhotonPlaneSlack: photons on a parallel surface a gap g = gamma r behind
// the query (facing the same way, so the normal filter passes them) count
// only where |d.n| <= slack |d|, i.e. beyond a = gamma sqrt(1/slack^2 - 1) of
// the query in the plane. The kernel's mass there is (1 - gamma^2/slack^2)^2
// (the Epanechnikov kernel's mass between a and sqrt(1 - gamma^2), of r):
// none from gamma = slack on; the plain kernel would take (1 - gamma^2)^2.
TEST(PhotonKernel, ParallelSurfaceBehindDoesNotCount) {
  auto scene = floor_scene(false);
  const Query q = query(*scene, {-0.5f, 1, 0}, {0, -1, 0});
  const int n = int(std::lround(0.2f / kSpacing));
  for (double gamma : {0.02, 0.05, 0.09, 0.11, 0.3, 0.8}) {
    const float y = -float(gamma * kRadius);
    auto map = PhotonMap::from_photons(
        grid({-0.6f, y, -0.1f}, {1, 0, 0}, {0, 0, 1}, n, n, {0, 1, 0}, normalize(Vec3{0.2f, 1, 0.1f})), 1);
    const double slack = kPhotonPlaneSlack, ratio = gamma / slack;
    const double want = ratio < 1 ? (1 - ratio * ratio) * (1 - ratio * ratio) : 0;
    const double got = estimate(*scene, *map, q, false) / expected_radiance();
    std::printf("parallel surface %.2f r behind: %.4f of a surface's density counts (expected %.4f; no filter %.4f)\n",
                gamma, got, want, (1 - gamma * gamma) * (1 - gamma * gamma));
    if (want == 0) {
      EXPECT_EQ(got, 0.0) << "gap " << gamma << " r";
    } else {
      EXPECT_NEAR(got, want, 0.01) << "gap " << gamma << " r";  // the grid discretises the kernel: < 1%
    }
  }
}

// The same filter passes every photon of a curved surface: on a sphere the
// chord between two points is perpendicular to the bisector of their normals.
// Photons spread evenly over a sphere of radius 3 r (a Fibonacci lattice, so
// 1% from the lattice), and the ball of radius r cuts a cap of area pi r^2
// (Archimedes), so the plain kernel reads the density exactly, filter or not.
TEST(PhotonKernel, CurvedSurfacePassesThePlaneFilter) {
  const float sphere_r = 3 * kRadius;
  auto scene = build(scene_from_json(std::string(R"({"shapes": [{"sphere": {"center": [0, 0, 0], "radius": )") +
                                     std::to_string(sphere_r) + "}, " + kDiffuse + "}]}"));
  const int count = 400000;
  std::vector<Photon> photons;
  const float golden = kPi * (3 - std::sqrt(5.0f));
  for (int i = 0; i < count; ++i) {
    const float z = 1 - 2 * (i + 0.5f) / count, s = std::sqrt(1 - z * z);
    const Vec3 n{s * std::cos(golden * i), z, s * std::sin(golden * i)};
    photons.push_back({n * sphere_r, n, n, Rgb(1)});  // arriving along the normal
  }
  auto map = PhotonMap::from_photons(photons, 1);
  const double density = count / (4 * kPi * sphere_r * sphere_r);
  for (Vec3 dir : {Vec3{0, -1, 0}, normalize(Vec3{0.3f, -0.5f, 0.8f})}) {
    const Query q = query(*scene, dir * -1.0f, dir);
    const Vec3 n = normalize(q.hit.p);
    // Each photon adds f |cos_s| / |cos_g| = albedo / pi (a sphere's shading normal is its geometric one).
    const double want = kAlbedo / kPi * density;
    GatherOptions no_filter;
    no_filter.plane_slack = 2;  // |d.b| <= 2 |d| always holds
    const double filtered = estimate(*scene, *map, q, false) / want;
    const double unfiltered =
        photon_density_estimate(q.hit, q.sp, scene->material_of(q.hit), *map, kRadius, no_filter).r / want;
    std::printf("sphere of 3 r at (%.2f, %.2f, %.2f): filtered %.4f, unfiltered %.4f of the density\n", n.x, n.y, n.z,
                filtered, unfiltered);
    EXPECT_EQ(filtered, unfiltered);
    EXPECT_NEAR(filtered, 1.0, 0.01);  // the lattice discretises the kernel: < 1%
  }
}

}  // namespace
}  // namespace snell::test
