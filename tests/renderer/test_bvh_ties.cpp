// A ray that meets several primitives at once (through an edge two triangles
// share, a vertex, a face lying on another) gets the same closest hit from
// every query: single rays, coherent and incoherent packets, whatever other
// rays share its packet (embree/bvh.cpp, LeastHitContext: the least (t,
// geometry, primitive)). Embree alone returns the tied primitive it tests last,
// which depends on the traversal; the batched path tracer picks its traversal
// by timing and a pass's first sample decides which rays share a packet, so a
// pixel's value depended on where its pass began (test_determinism.cpp,
// SampleRangesRenderTheSameSamples).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <numeric>
#include <random>
#include <vector>

#include "core/lanes.h"
#include "embree/bvh.h"
#include "snell/scene.h"

namespace snell::test {
namespace {

// A kGrid x kGrid grid of unit cells in the plane z = 0, two triangles per cell
// (split along the diagonal from (x, y) to (x + 1, y + 1)), and a quad lying on
// the cells [0, 2] x [0, 2]: geometry 0 (triangles), geometry 1 (quads).
constexpr int kGrid = 4;
constexpr double kQuadSize = 2;

struct Grid {
  std::vector<float> vertices;  // x y z per vertex, then one float of the tail padding Embree wants
  std::vector<uint32_t> indices;
  std::vector<float> quad_vertices;
  std::vector<uint32_t> quad_indices;

  Grid() {
    for (int y = 0; y <= kGrid; ++y)
      for (int x = 0; x <= kGrid; ++x) vertices.insert(vertices.end(), {float(x), float(y), 0.0f});
    vertices.push_back(0.0f);
    auto v = [](int x, int y) { return uint32_t(y * (kGrid + 1) + x); };
    for (int y = 0; y < kGrid; ++y)
      for (int x = 0; x < kGrid; ++x)
        indices.insert(indices.end(), {v(x, y), v(x + 1, y), v(x + 1, y + 1), v(x, y), v(x + 1, y + 1), v(x, y + 1)});
    const float s = float(kQuadSize);
    quad_vertices = {0, 0, 0, s, 0, 0, s, s, 0, 0, s, 0, 0};
    quad_indices = {0, 1, 2, 3};
  }
  GeometryArrays arrays() const { return {vertices, indices, quad_vertices, quad_indices, {}}; }

  // Whether triangle `prim` contains (x, y), edges included; exact for the
  // dyadic points used here.
  bool triangle_contains(uint32_t prim, double x, double y) const {
    double px[3], py[3];
    for (int k = 0; k < 3; ++k) {
      px[k] = vertices[3 * indices[3 * prim + k]];
      py[k] = vertices[3 * indices[3 * prim + k] + 1];
    }
    bool neg = false, pos = false;
    for (int k = 0; k < 3; ++k) {
      const int j = (k + 1) % 3;
      const double e = (px[j] - px[k]) * (y - py[k]) - (py[j] - py[k]) * (x - px[k]);
      neg |= e < 0;
      pos |= e > 0;
    }
    return !(neg && pos);
  }
  bool contains(uint8_t type, uint32_t prim, double x, double y) const {
    if (type == uint8_t(GeometryType::Quads)) return prim == 0 && x <= kQuadSize && y <= kQuadSize;
    return type == uint8_t(GeometryType::Triangles) && prim < indices.size() / 3 && triangle_contains(prim, x, y);
  }
  // The primitives containing (x, y): all lie in z = 0, so a ray meets them at
  // one point (Embree's t of each may differ in the last bit).
  int containing(double x, double y) const {
    int n = x <= kQuadSize && y <= kQuadSize ? 1 : 0;
    for (uint32_t p = 0; p < indices.size() / 3; ++p) n += triangle_contains(p, x, y);
    return n;
  }
};

struct TestRay {
  Vec3 o, d;
  double x, y;  // where it meets the plane
};

// Rays onto inner edges, vertices and interiors of the grid from several
// directions (so packets mix octants and orders), with coordinates of few bits
// so that Embree's watertight test meets a point of an edge exactly: a tie.
// No direction component is 0: a ray with one, lying in the plane of a
// bounding box's face, meets Embree's slab test as 0 * inf, which its
// traversals treat differently (a ray's hit then depends on the traversal
// whatever the filter does; camera and BSDF rays have one with probability
// about 2^-24 and then start in a box's face almost never).
std::vector<TestRay> tie_rays() {
  std::mt19937 rng(5);
  auto eighth = [&](int below) { return double(std::uniform_int_distribution<int>(1, 8 * below - 1)(rng)) / 8; };
  auto whole = [&](int below) { return double(std::uniform_int_distribution<int>(1, below - 1)(rng)); };
  const double slopes[] = {-1, -0.5, -0.25, 0.25, 0.5, 1};
  std::vector<TestRay> rays;
  for (int i = 0; i < 4096; ++i) {
    double x, y;
    switch (i % 5) {
      case 0: x = whole(kGrid), y = eighth(kGrid); break;  // a vertical edge
      case 1: x = eighth(kGrid), y = whole(kGrid); break;  // a horizontal edge
      case 2: {                                            // a diagonal
        const double f = eighth(1);
        x = whole(kGrid) - 1 + f, y = whole(kGrid) - 1 + f;
        break;
      }
      case 3: x = whole(kGrid), y = whole(kGrid); break;  // a vertex
      default: x = eighth(kGrid), y = eighth(kGrid);      // anywhere
    }
    const double a = slopes[rng() % 6], b = slopes[rng() % 6], h = double(1 << (rng() % 3));
    // Above or below the plane: both faces.
    const double up = (rng() % 2) ? 1 : -1;
    rays.push_back({Vec3{float(x + a), float(y + b), float(up * h)}, Vec3{float(-a), float(-b), float(-up * h)}, x, y});
  }
  return rays;
}

struct Hit {
  uint32_t prim;
  uint8_t type;
  float t;
  bool operator==(const Hit& o) const { return prim == o.prim && type == o.type; }
};

// The stream's hits in the order of `order`, traced as packets of that order.
std::vector<Hit> stream_hits(const Bvh& bvh, const std::vector<TestRay>& rays, const std::vector<size_t>& order,
                             bool coherent) {
  const size_t n = rays.size();
  LaneArray<float> ox(n), oy(n), oz(n), dx(n), dy(n), dz(n), t_far(n), t(n);
  LaneArray<uint32_t> prim(n);
  LaneArray<uint8_t> type(n);
  for (size_t j = 0; j < n; ++j) {
    const TestRay& r = rays[order[j]];
    ox[j] = r.o.x, oy[j] = r.o.y, oz[j] = r.o.z, dx[j] = r.d.x, dy[j] = r.d.y, dz[j] = r.d.z;
    t_far[j] = 1e30f;
  }
  bvh.intersect_stream({ox.data(), oy.data(), oz.data(), dx.data(), dy.data(), dz.data(), t_far.data()}, n,
                       {prim.data(), type.data(), t.data()}, coherent);
  std::vector<Hit> hits(n);
  for (size_t j = 0; j < n; ++j) hits[order[j]] = {prim[j], type[j], t[j]};
  return hits;
}

TEST(BvhTies, EveryQueryKeepsTheSameOfTiedPrimitives) {
  const Grid grid;
  auto device = make_device();
  const Bvh bvh(*device, grid.arrays());
  const std::vector<TestRay> rays = tie_rays();
  std::vector<size_t> in_order(rays.size());
  std::iota(in_order.begin(), in_order.end(), size_t{0});
  std::vector<size_t> shuffled = in_order;
  std::shuffle(shuffled.begin(), shuffled.end(), std::mt19937(11));
  const char* names[4] = {"coherent", "incoherent", "coherent, other packets", "incoherent, other packets"};
  const std::vector<Hit> packets[4] = {stream_hits(bvh, rays, in_order, true), stream_hits(bvh, rays, in_order, false),
                                       stream_hits(bvh, rays, shuffled, true), stream_hits(bvh, rays, shuffled, false)};
  int ties = 0, differing = 0;
  for (size_t i = 0; i < rays.size(); ++i) {
    const TestRay& r = rays[i];
    RayHit single;
    ASSERT_TRUE(bvh.intersect(r.o, r.d, 1e30f, &single)) << "ray " << i;
    const Hit hit{single.prim, uint8_t(single.type), single.t};
    ASSERT_TRUE(grid.contains(hit.type, hit.prim, r.x, r.y)) << "ray " << i << " met a primitive off its point";
    ties += grid.containing(r.x, r.y) > 1;
    // o + 1 d is the point: Embree's t is 1 to a few ulp, so 2^-22 tells it
    // from t plus the filter's slack (2^-20 of t), which must not leak out.
    EXPECT_NEAR(hit.t, 1.0f, 0x1p-22f) << "ray " << i << ", single";
    for (int q = 0; q < 4; ++q) {
      EXPECT_NEAR(packets[q][i].t, 1.0f, 0x1p-22f) << "ray " << i << ", " << names[q];
      if (!(packets[q][i] == hit) && differing++ < 10)
        ADD_FAILURE() << "ray " << i << " from (" << r.o.x << ", " << r.o.y << ", " << r.o.z << ") onto (" << r.x
                      << ", " << r.y << "), met by " << grid.containing(r.x, r.y) << " primitives: single ray type "
                      << int(hit.type) << " primitive " << hit.prim << ", " << names[q] << " type "
                      << int(packets[q][i].type) << " primitive " << packets[q][i].prim;
    }
  }
  EXPECT_EQ(differing, 0);
  // Most rays are ties: the test is about them.
  EXPECT_GT(ties, int(rays.size()) * 3 / 4);
}

}  // namespace
}  // namespace snell::test
