#include "embree/bvh.h"

#include <embree3/rtcore.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <algorithm>
#include <bit>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <type_traits>

namespace snell {
namespace {

// --- Ties: the closest hit is the least (t, geometry, primitive) -----------------
//
// A ray through an edge that two triangles share (a quad's diagonal, the corner
// edge of a box), or onto a face lying on another, meets several primitives at
// the same t, or at t's a rounding apart: watertight traversal counts a point of
// an edge as inside both triangles. Embree keeps a candidate when its own test
// t <= tfar passes, so on its own it returns whichever of them it happens to
// test last, and that order differs between its coherent packet traversal, its
// incoherent one and its single-ray one, and with the other rays of a packet.
// The renderer rebuilds a hit from its primitive (plane, normal, material), so
// a tie decided the other way is another sample value: across a box's edge,
// another face. The batched path tracer picks the traversal by timing
// (integrators/ray_queue.h) and a pass's first sample decides which rays share
// a batch and a packet, so a sample's value depended on where its pass began
// (the Cornell box at 64x64, 811 spp in the service's passes differed from the
// CLI by up to 940 ulp).
//
// So every closest-hit query runs keep_least_hit, which keeps a candidate only
// if it is less than the hit kept so far in (t, geometry id, primitive id), t
// being the candidate's t as Embree computed it. With a filter installed,
// Embree offers it every candidate that passes t <= tfar, each of a leaf's in
// turn (kernels/geometry/intersector_epilog.h, 3.13). That test compares T <=
// den * tfar before dividing, which can reject a candidate whose t is the kept
// one's, so the filter leaves tfar kTieSlack above the kept t: every candidate
// not greater is then offered, the least is kept and never displaced, and the
// hit is a function of the ray alone (as long as Embree computes a primitive's
// t alike in every traversal, which tests/renderer/test_bvh_ties.cpp checks).
constexpr int kMaxPacket = 16;
// Far above the last-bit difference between Embree's test and its t (a
// division against a product: a few ulp). It only lets more candidates reach
// the filter, which compares t itself, so it changes no hit: a larger one
// would only cost more tests.
constexpr float kTieSlack = 0x1p-20f;
struct LeastHitContext {
  RTCIntersectContext base;  // first: the context Embree hands the filter is this object
  float t[kMaxPacket];       // per ray of the packet (the ray's id): the hit kept so far
  uint64_t key[kMaxPacket];

  explicit LeastHitContext(bool coherent);
  void reset(int rays) {
    for (int k = 0; k < rays; ++k) {
      t[k] = std::numeric_limits<float>::infinity();
      key[k] = ~uint64_t{0};
    }
  }
};

// The lanes of a filter call's valid mask (-1: valid) as bits. Packets of 8
// (AVX2's) take two SSE2 compares, the x86-64 baseline; a loop otherwise.
inline uint32_t valid_lanes(const int* valid, unsigned n) {
#if defined(__SSE2__)
  if (n == 8) {
    const __m128i all = _mm_set1_epi32(-1);
    const __m128i lo = _mm_cmpeq_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(valid)), all);
    const __m128i hi = _mm_cmpeq_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(valid + 4)), all);
    return uint32_t(_mm_movemask_ps(_mm_castsi128_ps(lo))) | uint32_t(_mm_movemask_ps(_mm_castsi128_ps(hi))) << 4;
  }
#endif
  uint32_t live = 0;
  for (unsigned i = 0; i < n; ++i) live |= uint32_t(valid[i] == -1) << i;
  return live;
}

// Embree calls this for every candidate of a leaf, for a packet's rays or a
// single one (N is the packet's width, and in its hybrid traversal mostly one
// lane is valid), so it is written to be cheap: the valid lanes are visited as
// the bits of a mask and the choice is made without branches, which cost a
// misprediction per candidate when the valid pattern is random.
void keep_least_hit(const RTCFilterFunctionNArguments* args) {
  auto* c = reinterpret_cast<LeastHitContext*>(args->context);
  const unsigned n = args->N;
  int* valid = args->valid;
  uint32_t live = valid_lanes(valid, n);
  while (live != 0) {
    const unsigned i = unsigned(std::countr_zero(live));
    live &= live - 1;
    const unsigned k = RTCRayN_id(args->ray, n, i);
    float& tfar = RTCRayN_tfar(args->ray, n, i);
    const float t = tfar;  // the candidate's: Embree sets tfar to it before the filter
    const uint64_t key = uint64_t(RTCHitN_geomID(args->hit, n, i)) << 32 | RTCHitN_primID(args->hit, n, i);
    // Bitwise, not ||: a short circuit compiles to a branch that a random
    // order of candidates mispredicts.
    const bool keep = (t < c->t[k]) | ((t == c->t[k]) & (key < c->key[k]));
    c->t[k] = keep ? t : c->t[k];
    c->key[k] = keep ? key : c->key[k];
    tfar = keep ? t + t * kTieSlack : t;
    valid[i] = keep ? -1 : 0;  // a rejected one: Embree restores tfar, the kept hit's, with its slack
  }
}

LeastHitContext::LeastHitContext(bool coherent) {
  rtcInitIntersectContext(&base);
  base.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  base.filter = keep_least_hit;
}

// Packet types by width.
template <int K> struct Packet;
template <> struct Packet<4> { using RayHit = RTCRayHit4; using Ray = RTCRay4; };
template <> struct Packet<8> { using RayHit = RTCRayHit8; using Ray = RTCRay8; };
template <> struct Packet<16> { using RayHit = RTCRayHit16; using Ray = RTCRay16; };

inline void intersect_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRayHit4* r) { rtcIntersect4(valid, s, c, r); }
inline void intersect_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRayHit8* r) { rtcIntersect8(valid, s, c, r); }
inline void intersect_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRayHit16* r) { rtcIntersect16(valid, s, c, r); }
inline void occluded_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRay4* r) { rtcOccluded4(valid, s, c, r); }
inline void occluded_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRay8* r) { rtcOccluded8(valid, s, c, r); }
inline void occluded_packet(const int* valid, RTCScene s, RTCIntersectContext* c, RTCRay16* r) { rtcOccluded16(valid, s, c, r); }

// Where a packet's rays come from: a stream's rays i .. i + K in order, or
// the entries order[i .. i + K) of unsorted arrays. Lanes past n are invalid.
// The fields Snell never varies (tnear, time, mask, id, flags) were set once.
struct InOrder {
  const RayStream& s;
  template <int K, typename R>
  void load(size_t i, size_t n, R& ray, int* valid) const {
    constexpr size_t bytes = K * sizeof(float);
    std::memcpy(ray.org_x, s.ox + i, bytes);
    std::memcpy(ray.org_y, s.oy + i, bytes);
    std::memcpy(ray.org_z, s.oz + i, bytes);
    std::memcpy(ray.dir_x, s.dx + i, bytes);
    std::memcpy(ray.dir_y, s.dy + i, bytes);
    std::memcpy(ray.dir_z, s.dz + i, bytes);
    std::memcpy(ray.tfar, s.t_far + i, bytes);
    for (int k = 0; k < K; ++k) valid[k] = i + size_t(k) < n ? -1 : 0;
  }
  size_t at(size_t j) const { return j; }
};
struct Gathered {
  const RayStream& s;
  const uint32_t* order;
  template <int K, typename R>
  void load(size_t i, size_t n, R& ray, int* valid) const {
    const int m = int(std::min<size_t>(K, n - i));
    for (int k = 0; k < K; ++k) {
      // A tail lane repeats the packet's first ray, so that every lane holds a
      // real ray; it is invalid and so never traced.
      const uint32_t e = order[i + size_t(k < m ? k : 0)];
      ray.org_x[k] = s.ox[e];
      ray.org_y[k] = s.oy[e];
      ray.org_z[k] = s.oz[e];
      ray.dir_x[k] = s.dx[e];
      ray.dir_y[k] = s.dy[e];
      ray.dir_z[k] = s.dz[e];
      ray.tfar[k] = s.t_far ? s.t_far[e] : std::numeric_limits<float>::infinity();
      valid[k] = k < m ? -1 : 0;
    }
  }
  size_t at(size_t j) const { return order[j]; }
};

template <int K, typename R>
void init_constant_fields(R& ray) {
  for (int k = 0; k < K; ++k) {
    ray.tnear[k] = 0.0f;  // origins are already offset off the surface by its error bound
    ray.time[k] = 0.0f;
    ray.mask[k] = 0xFFFFFFFFu;
    ray.id[k] = unsigned(k);  // the ray's slot in LeastHitContext
    ray.flags[k] = 0;
  }
}

// Rays of a stream are sorted by direction octant and origin cell before they
// come here, so the rays of one packet are alike. On the path tracer's
// recorded rays (Cornell box, 1024-ray batches sorted so, thread CPU time,
// this machine's AVX-512 Embree): rtcIntersect16 coherent 17.9 Mrays/s,
// incoherent 9.4, rtcIntersect1 8.0; rtcOccluded16 coherent 31.9, incoherent
// 27.4, rtcOccluded1 11.1. Unsorted, the coherent flag halves the rate instead
// (4.9 Mrays/s). Which traversal wins depends on the scene (the glass blob's
// 1280 triangles trace 6% faster incoherent), so the caller picks it by
// measurement (RayQueue). The stream calls rtcIntersectNp/NM ran no faster
// than these packets (16.7 / 33.7 Mrays/s) and copy no less.
template <int K, typename Source, typename Hits>
void intersect_packets(RTCScene scene, const uint32_t* geom_type, const Source& source, size_t n, const Hits& h,
                       bool coherent) {
  static_assert(K <= kMaxPacket);
  alignas(64) typename Packet<K>::RayHit rh;
  alignas(64) int valid[K];
  init_constant_fields<K>(rh.ray);
  LeastHitContext context(coherent);
  for (size_t i = 0; i < n; i += K) {
    source.template load<K>(i, n, rh.ray, valid);
    for (int k = 0; k < K; ++k) {
      rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
      rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
    }
    context.reset(K);
    intersect_packet(valid, scene, &context.base, &rh);
    const int m = int(std::min<size_t>(K, n - i));
    for (int k = 0; k < m; ++k) {
      const unsigned g = rh.hit.geomID[k];
      const size_t e = source.at(i + size_t(k));
      h.prim[e] = g == RTC_INVALID_GEOMETRY_ID ? kNoHit : rh.hit.primID[k];
      using Type = std::remove_pointer_t<decltype(h.type)>;  // a byte in a HitStream, a word in ScatteredHits
      h.type[e] = g == RTC_INVALID_GEOMETRY_ID ? Type{0} : Type(geom_type[g]);
      h.t[e] = g == RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar[k] : context.t[k];  // tfar has the slack
    }
  }
}

template <int K, typename Source>
void occluded_packets(RTCScene scene, const Source& source, size_t n, uint8_t* occluded, bool coherent) {
  alignas(64) typename Packet<K>::Ray ray;
  alignas(64) int valid[K];
  init_constant_fields<K>(ray);
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  context.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
  for (size_t i = 0; i < n; i += K) {
    source.template load<K>(i, n, ray, valid);
    occluded_packet(valid, scene, &context, &ray);
    const int m = int(std::min<size_t>(K, n - i));
    for (int k = 0; k < m; ++k) occluded[source.at(i + size_t(k))] = ray.tfar[k] < 0 ? 1 : 0;  // Embree sets tfar to -inf on a hit
  }
}

// Packets as wide as Bvh::packet_width, but for the incoherent closest-hit
// traversal on AVX-512: packets of 8 beat those of 16 there (the glass scene's
// sorted rays: 12.5 against 10.9 Mrays/s), Embree's hybrid traversal falling
// back to single rays sooner in a narrower packet.
template <typename Source, typename Hits>
void intersect_any(RTCScene scene, int width, const uint32_t* geom_type, const Source& source, size_t n,
                   const Hits& hits, bool coherent) {
  switch (coherent || width < 16 ? width : 8) {
    case 16: return intersect_packets<16>(scene, geom_type, source, n, hits, coherent);
    case 8: return intersect_packets<8>(scene, geom_type, source, n, hits, coherent);
    default: return intersect_packets<4>(scene, geom_type, source, n, hits, coherent);
  }
}

template <typename Source>
void occluded_any(RTCScene scene, int width, const Source& source, size_t n, uint8_t* occluded, bool coherent) {
  switch (width) {
    case 16: return occluded_packets<16>(scene, source, n, occluded, coherent);
    case 8: return occluded_packets<8>(scene, source, n, occluded, coherent);
    default: return occluded_packets<4>(scene, source, n, occluded, coherent);
  }
}

RTCGeometry new_shared_geometry(RTCDevice device, RTCGeometryType type, RTCFormat vertex_format, size_t vertex_stride,
                                std::span<const float> vertices, RTCFormat index_format, size_t index_stride,
                                std::span<const uint32_t> indices) {
  RTCGeometry g = rtcNewGeometry(device, type);
  const size_t vertex_count = vertices.size() * sizeof(float) / vertex_stride;
  rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, vertex_format, vertices.data(), 0, vertex_stride,
                             vertex_count);
  if (!indices.empty())
    rtcSetSharedGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, index_format, indices.data(), 0, index_stride,
                               indices.size() * sizeof(uint32_t) / index_stride);
  rtcCommitGeometry(g);
  return g;
}

}  // namespace

Bvh::Bvh(Device& device, const GeometryArrays& a) {
  std::lock_guard lock(device.build_mutex());
  const int64_t before = device.bytes_in_use();
  auto dev = static_cast<RTCDevice>(device.handle());
  // Without filters Embree would decide ties by traversal order (LeastHitContext).
  if (!rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_FILTER_FUNCTION_SUPPORTED))
    throw std::runtime_error("Embree was built without filter functions, which deterministic hits need");
  RTCScene scene = rtcNewScene(dev);
  // Watertight traversal: rays through shared edges never slip between triangles.
  // Context filters: ties between primitives are decided by LeastHitContext.
  rtcSetSceneFlags(scene, RTC_SCENE_FLAG_ROBUST | RTC_SCENE_FLAG_CONTEXT_FILTER_FUNCTION);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_HIGH);

  auto attach = [&](RTCGeometry g, GeometryType type) {
    const unsigned id = rtcAttachGeometry(scene, g);
    rtcReleaseGeometry(g);  // the scene owns it now
    geom_type_[id] = uint32_t(type);
    ++geometries_;
  };
  if (!a.triangle_indices.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                               a.triangle_vertices, RTC_FORMAT_UINT3, 3 * sizeof(uint32_t), a.triangle_indices),
           GeometryType::Triangles);
  if (!a.quad_indices.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_QUAD, RTC_FORMAT_FLOAT3, 3 * sizeof(float), a.quad_vertices,
                               RTC_FORMAT_UINT4, 4 * sizeof(uint32_t), a.quad_indices),
           GeometryType::Quads);
  if (!a.spheres.empty())
    attach(new_shared_geometry(dev, RTC_GEOMETRY_TYPE_SPHERE_POINT, RTC_FORMAT_FLOAT4, 4 * sizeof(float), a.spheres,
                               RTC_FORMAT_UINT, 0, {}),
           GeometryType::Spheres);
  rtcCommitScene(scene);
  if (rtcGetDeviceError(dev) != RTC_ERROR_NONE) {
    rtcReleaseScene(scene);
    throw std::runtime_error("Embree could not build the scene");
  }
  scene_ = scene;
  bytes_ = device.bytes_in_use() - before;
  // Packets as wide as Embree's kernels on this CPU: narrower ones leave lanes
  // idle, wider ones are emulated by splitting.
  if (rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED)) packet_width_ = 16;
  else if (rtcGetDeviceProperty(dev, RTC_DEVICE_PROPERTY_NATIVE_RAY8_SUPPORTED)) packet_width_ = 8;
}

Bvh::~Bvh() {
  if (scene_) rtcReleaseScene(static_cast<RTCScene>(scene_));
}

bool Bvh::intersect(Vec3 o, Vec3 d, float t_far, RayHit* hit) const {
  LeastHitContext context(false);
  context.reset(1);
  RTCRayHit rh;
  rh.ray.org_x = o.x;
  rh.ray.org_y = o.y;
  rh.ray.org_z = o.z;
  rh.ray.dir_x = d.x;
  rh.ray.dir_y = d.y;
  rh.ray.dir_z = d.z;
  rh.ray.tnear = 0.0f;  // origins are already offset off the surface by its error bound
  rh.ray.tfar = t_far;
  rh.ray.time = 0;
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.id = 0;
  rh.ray.flags = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(static_cast<RTCScene>(scene_), &context.base, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return false;
  hit->t = context.t[0];  // tfar has the slack
  hit->u = rh.hit.u;
  hit->v = rh.hit.v;
  hit->type = GeometryType(geom_type_[rh.hit.geomID]);
  hit->prim = rh.hit.primID;
  hit->ng = {rh.hit.Ng_x, rh.hit.Ng_y, rh.hit.Ng_z};
  return true;
}

bool Bvh::occluded(Vec3 o, Vec3 d, float t_far) const {
  RTCIntersectContext context;
  rtcInitIntersectContext(&context);
  RTCRay ray;
  ray.org_x = o.x;
  ray.org_y = o.y;
  ray.org_z = o.z;
  ray.dir_x = d.x;
  ray.dir_y = d.y;
  ray.dir_z = d.z;
  ray.tnear = 0.0f;
  ray.tfar = t_far;
  ray.time = 0;
  ray.mask = 0xFFFFFFFFu;
  ray.id = 0;
  ray.flags = 0;
  rtcOccluded1(static_cast<RTCScene>(scene_), &context, &ray);
  return ray.tfar < 0;  // Embree sets tfar to -inf on a hit
}

}  // namespace snell

namespace snell {

void Bvh::intersect_stream(const RayStream& rays, size_t n, const HitStream& hits, bool coherent) const {
  intersect_any(static_cast<RTCScene>(scene_), packet_width_, geom_type_, InOrder{rays}, n, hits, coherent);
}

void Bvh::occluded_stream(const RayStream& rays, size_t n, uint8_t* occluded, bool coherent) const {
  occluded_any(static_cast<RTCScene>(scene_), packet_width_, InOrder{rays}, n, occluded, coherent);
}

void Bvh::intersect_gathered(const RayStream& rays, const uint32_t* order, size_t n, const ScatteredHits& hits,
                             bool coherent) const {
  intersect_any(static_cast<RTCScene>(scene_), packet_width_, geom_type_, Gathered{rays, order}, n, hits, coherent);
}

void Bvh::occluded_gathered(const RayStream& rays, const uint32_t* order, size_t n, uint8_t* occluded,
                            bool coherent) const {
  occluded_any(static_cast<RTCScene>(scene_), packet_width_, Gathered{rays, order}, n, occluded, coherent);
}

}  // namespace snell
