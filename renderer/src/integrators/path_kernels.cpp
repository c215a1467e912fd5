// Highway compiles this file once per target (foreach_target.h); the
// HWY_ONCE part at the end dispatches to the best one at run time.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "integrators/path_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include "core/simd-inl.h"
#include "integrators/path_batch.h"
#include "materials/diffuse-inl.h"
#include "materials/rough_conductor-inl.h"
#include "integrators/path_kernels.h"

HWY_BEFORE_NAMESPACE();
namespace snell::HWY_NAMESPACE {

HWY_INLINE MF AsMask(hn::Mask<DU> m) { return hn::RebindMask(DF(), m); }
HWY_INLINE MF AsMaskI(hn::Mask<DI> m) { return hn::RebindMask(DF(), m); }
HWY_INLINE hn::Mask<DU> UMask(MF m) { return hn::RebindMask(DU(), m); }
HWY_INLINE VU Flag(MF m) { return hn::IfThenElseZero(UMask(m), hn::Set(DU(), 1u)); }

HWY_INLINE VU GatherU(const uint32_t* p, VI idx) {
  return hn::BitCast(DU(), hn::GatherIndex(DI(), reinterpret_cast<const int32_t*>(p), idx));
}
HWY_INLINE VI GatherI(const int32_t* p, VI idx) { return hn::GatherIndex(DI(), p, idx); }
HWY_INLINE VF GatherF(const float* p, VI idx) { return hn::GatherIndex(DF(), p, idx); }
HWY_INLINE V3 Gather3(const std::vector<float>* v, VI idx) { return Gather3(v[0].data(), v[1].data(), v[2].data(), idx); }
// Bytes per shape, widened.
HWY_INLINE VU GatherBytes(const uint8_t* p, VI idx) {
  alignas(64) int32_t i[HWY_MAX_BYTES / 4];
  alignas(64) uint32_t out[HWY_MAX_BYTES / 4];
  hn::Store(idx, DI(), i);
  for (size_t k = 0; k < hn::Lanes(DI()); ++k) out[k] = p[i[k]];
  return hn::Load(DU(), out);
}

// --- Access to a batch's lanes -----------------------------------------------------

// v into the lanes of m at p (aligned, a whole vector of the thread's own
// lanes). AVX-512 has a masked store; AVX2's (vmaskmovps) is microcoded on
// AMD's cores, and perf put the instructions after Hits' run of them at a
// third of its samples (AMD EPYC, Cornell box, split 1). There the lanes
// outside m are rewritten with what they held: the arrays belong to one
// thread's batch, so nothing else writes them meanwhile.
template <class D>
HWY_INLINE void StoreMasked(hn::Vec<D> v, hn::Mask<D> m, D d, hn::TFromD<D>* p) {
#if HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL
  hn::BlendedStore(v, m, d, p);
#else
  hn::Store(hn::IfThenElse(m, v, hn::Load(d, p)), d, p);
#endif
}

// A run of lanes [i, i + N): whole-vector loads, stores masked to the lanes given.
struct Dense {
  size_t i;
  VF GetF(const LaneArray<float>& a) const { return hn::Load(DF(), a.data() + i); }
  VU GetU(const LaneArray<uint32_t>& a) const { return hn::Load(DU(), a.data() + i); }
  V3 Get3(const Vec3Lanes& v) const { return Load3(v.x.data(), v.y.data(), v.z.data(), i); }
  V3 Get3(const RgbLanes& v) const { return Load3(v.r.data(), v.g.data(), v.b.data(), i); }
  void PutF(LaneArray<float>& a, VF v, MF m) const { StoreMasked(v, m, DF(), a.data() + i); }
  void PutU(LaneArray<uint32_t>& a, VU v, MF m) const { StoreMasked(v, UMask(m), DU(), a.data() + i); }
  void Put3(Vec3Lanes& a, const V3& v, MF m) const {
    PutF(a.x, v.x, m);
    PutF(a.y, v.y, m);
    PutF(a.z, v.z, m);
  }
  void Put3(RgbLanes& a, const V3& v, MF m) const {
    PutF(a.r, v.x, m);
    PutF(a.g, v.y, m);
    PutF(a.b, v.z, m);
  }
  VI Lanes() const { return hn::Iota(DI(), int32_t(i)); }
  LaneSampler Sampler(const PathLanes& l) const {
#if HWY_TARGET == HWY_SCALAR
    return LaneSampler({l.key[i]}, {l.index[i]}, GetU(l.dim));
#else
    return LaneSampler(LoadWide(l.key.data() + i), LoadWide(l.index.data() + i), GetU(l.dim));
#endif
  }
};

// The lanes of a list: gathers, and scatters in which lanes outside the mask
// write to the batch's scratch lane instead.
struct Listed {
  VI idx;
  VI scratch;
  VF GetF(const LaneArray<float>& a) const { return GatherF(a.data(), idx); }
  VU GetU(const LaneArray<uint32_t>& a) const { return GatherU(a.data(), idx); }
  V3 Get3(const Vec3Lanes& v) const { return Gather3(v.x.data(), v.y.data(), v.z.data(), idx); }
  V3 Get3(const RgbLanes& v) const { return Gather3(v.r.data(), v.g.data(), v.b.data(), idx); }
  VI To(MF m) const { return hn::IfThenElse(hn::RebindMask(DI(), m), idx, scratch); }
  void PutF(LaneArray<float>& a, VF v, MF m) const { hn::ScatterIndex(v, DF(), a.data(), To(m)); }
  void PutU(LaneArray<uint32_t>& a, VU v, MF m) const {
    hn::ScatterIndex(hn::BitCast(DI(), v), DI(), reinterpret_cast<int32_t*>(a.data()), To(m));
  }
  void Put3(Vec3Lanes& a, const V3& v, MF m) const { Scatter3(v, a.x.data(), a.y.data(), a.z.data(), To(m)); }
  void Put3(RgbLanes& a, const V3& v, MF m) const { Scatter3(v, a.r.data(), a.g.data(), a.b.data(), To(m)); }
  VI Lanes() const { return idx; }
  LaneSampler Sampler(const PathLanes& l) const {
    return LaneSampler(GatherWide(l.key.data(), idx), GatherWide(l.index.data(), idx), GetU(l.dim));
  }
};

HWY_INLINE Listed ListedAt(const uint32_t* list, uint32_t e, uint32_t scratch) {
  return {hn::BitCast(DI(), hn::LoadU(DU(), list + e)), hn::Set(DI(), int32_t(scratch))};
}

// Stores the lanes of a mask at p, packed, for every array the mask packs
// (ShadeAt packs seven with one mask): the permutation is worked out once.
// Whole-vector stores (the arrays have the room), never a compressing store
// to memory, which is microcoded and slow on Intel's AVX-512.
//
// On AVX2 the permutation comes from a static table rather than from
// hn::Compress: Highway 1.0.3's AVX2 Compress of 32-bit lanes declares its
// 1 KiB index table as a non-static local, and GCC rebuilds it on the stack
// at every call (a `rep movsq` of 128 words). perf put those copies at 29% of
// ShadeAt<Diffuse> and a fifth of Hits (Cornell box, split 1, 1 thread).
#if HWY_TARGET == HWY_AVX2
// Entry m: for each output lane k, in nibble k, the input lane it takes: the
// lanes of m in order, then the others (which the stores leave past the end).
struct CompressTable {
  uint32_t nibbles[256];
  constexpr CompressTable() : nibbles() {
    for (uint32_t m = 0; m < 256; ++m) {
      uint32_t packed = 0, out = 0;
      for (uint32_t pass = 0; pass < 2; ++pass)
        for (uint32_t lane = 0; lane < 8; ++lane)
          if (((m >> lane) & 1u) == (pass == 0 ? 1u : 0u)) packed |= lane << (4 * out++);
      nibbles[m] = packed;
    }
  }
};
inline constexpr CompressTable kCompress;

class Packer {
 public:
  explicit Packer(MF m) {
    const DU du;
    uint8_t bits[8] = {};
    hn::StoreMaskBits(DF(), m, bits);
    alignas(32) static constexpr uint32_t kShifts[8] = {0, 4, 8, 12, 16, 20, 24, 28};
    idx_ = hn::And(hn::Shr(hn::Set(du, kCompress.nibbles[bits[0]]), hn::Load(du, kShifts)), hn::Set(du, 7u));
    count_ = hn::CountTrue(DF(), m);  // popcnt (hwy::PopCount, compiled for the baseline, counts in software)
  }
  template <class D>
  size_t Store(hn::Vec<D> v, D d, hn::TFromD<D>* p) const {
    hn::StoreU(hn::TableLookupLanes(v, hn::IndicesFromVec(d, idx_)), d, p);
    return count_;
  }

 private:
  VU idx_;
  size_t count_;
};
#else
class Packer {
 public:
  explicit Packer(MF m) : m_(m) {}
  template <class D>
  size_t Store(hn::Vec<D> v, D d, hn::TFromD<D>* p) const {
    const auto m = hn::RebindMask(d, m_);
    hn::StoreU(hn::Compress(v, m), d, p);
    return hn::CountTrue(d, m);
  }

 private:
  MF m_;
};
#endif

// Append the lanes of m to a list.
HWY_INLINE void Append(uint32_t* list, uint32_t& count, VI lanes, MF m) {
  count += uint32_t(Packer(m).Store(hn::BitCast(DU(), lanes), DU(), list + count));
}

// --- Camera rays ------------------------------------------------------------------

// The sampler of lanes [i, i + N), i not necessarily a multiple of N.
HWY_INLINE LaneSampler SamplerAt(const PathLanes& l, size_t i) {
#if HWY_TARGET == HWY_SCALAR
  return LaneSampler({l.key[i]}, {l.index[i]}, hn::LoadU(DU(), l.dim.data() + i));
#else
  const D64 d64;
  const size_t half = hn::Lanes(d64);
  return LaneSampler({hn::LoadU(d64, l.key.data() + i), hn::LoadU(d64, l.key.data() + i + half)},
                     {hn::LoadU(d64, l.index.data() + i), hn::LoadU(d64, l.index.data() + i + half)},
                     hn::LoadU(DU(), l.dim.data() + i));
#endif
}

// The new lanes are a run [first, first + n) that need not start on a vector:
// unaligned whole-vector loads and stores, not the gathers and scatters of a
// list (AVX2 has no scatter; Highway's takes a store per lane).
void CameraRays(const Camera& camera, PathLanes& l, uint32_t first, uint32_t n) {
  const DF d;
  const DI di;
  const size_t N = hn::Lanes(d);
  const V3 forward = Splat3(camera.forward()), right = Splat3(camera.right()), up = Splat3(camera.up());
  const V3 origin = Splat3(camera.position());
  const VF width = hn::Set(d, float(camera.width())), height = hn::Set(d, float(camera.height()));
  const VF one = hn::Set(d, 1.0f), two = hn::Set(d, 2.0f);
  for (uint32_t e = 0; e < n; e += uint32_t(N)) {
    // Lanes past n are free (the scratch lane and the padding among them):
    // writing them is harmless.
    const size_t i = first + e;
    LaneSampler sampler = SamplerAt(l, i);
    VF jx, jy;
    sampler.Next2D(&jx, &jy);
    const VF x = hn::Add(hn::ConvertTo(d, hn::LoadU(di, l.px.data() + i)), jx);
    const VF y = hn::Add(hn::ConvertTo(d, hn::LoadU(di, l.py.data() + i)), jy);
    // Camera::generate.
    const VF sx = hn::Sub(hn::Div(hn::Mul(two, x), width), one);
    const VF sy = hn::Sub(one, hn::Div(hn::Mul(two, y), height));
    const V3 dir = Normalize3(Add3(Add3(forward, Mul3(right, sx)), Mul3(up, sy)));
    hn::StoreU(origin.x, d, l.o.x.data() + i);
    hn::StoreU(origin.y, d, l.o.y.data() + i);
    hn::StoreU(origin.z, d, l.o.z.data() + i);
    hn::StoreU(dir.x, d, l.d.x.data() + i);
    hn::StoreU(dir.y, d, l.d.y.data() + i);
    hn::StoreU(dir.z, d, l.d.z.data() + i);
    hn::StoreU(sampler.dim(), DU(), l.dim.data() + i);
  }
}

// --- Hits -------------------------------------------------------------------------

struct HitRecord {
  V3 p, p_error, ng, ns;
  VF t;
  VU shape;
};

// The vertex indices of triangles tri (every lane a triangle of the scene).
// On AVX2 a triangle's three are one 16-byte load (GatherPacked3Padded says
// why), but for the last triangle's, which would read past the array.
HWY_INLINE void TriangleIndices(const KernelScene& s, VI tri, VU& v0, VU& v1, VU& v2) {
#if HWY_TARGET == HWY_AVX2
  alignas(32) int32_t t[8];
  hn::Store(tri, DI(), t);
  __m128 rows[8];
  const size_t last = s.tri_shape.size() - 1;
  for (int k = 0; k < 8; ++k) {
    const size_t j = uint32_t(t[k]);
    const uint32_t* q = s.tri_indices + 3 * j;
    rows[k] = _mm_castsi128_ps(j < last ? _mm_loadu_si128(reinterpret_cast<const __m128i*>(q))
                                        : _mm_setr_epi32(int32_t(q[0]), int32_t(q[1]), int32_t(q[2]), 0));
  }
  const V3 v = TransposeRows3(rows);
  v0 = hn::BitCast(DU(), v.x);
  v1 = hn::BitCast(DU(), v.y);
  v2 = hn::BitCast(DU(), v.z);
#else
  const DI di;
  const VI i3 = hn::Mul(tri, hn::Set(di, 3));
  v0 = GatherU(s.tri_indices, i3);
  v1 = GatherU(s.tri_indices, hn::Add(i3, hn::Set(di, 1)));
  v2 = GatherU(s.tri_indices, hn::Add(i3, hn::Set(di, 2)));
#endif
}

// hit_along and make_hit for triangles (Scene::hit_along, Scene::make_hit).
void TriangleHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, MF m, HitRecord& h) {
  const DF d;
  const DI di;
  const VI tri = hn::BitCast(di, hn::IfThenElseZero(UMask(m), prim));
  VU v0, v1, v2;
  TriangleIndices(s, tri, v0, v1, v2);
  const V3 p0 = GatherPacked3Padded(s.tri_vertices, hn::BitCast(di, v0));
  const V3 p1 = GatherPacked3Padded(s.tri_vertices, hn::BitCast(di, v1));
  const V3 p2 = GatherPacked3Padded(s.tri_vertices, hn::BitCast(di, v2));
  // Moller-Trumbore relative to the first vertex.
  const V3 e1 = Sub3(p1, p0), e2 = Sub3(p2, p0);
  const V3 pv = Cross3(dir, e2);
  const VF inv_det = hn::Div(hn::Set(d, 1.0f), Dot3(e1, pv));
  const V3 tv = Sub3(o, p0);
  const V3 qv = Cross3(tv, e1);
  VF u = hn::Mul(Dot3(tv, pv), inv_det);
  VF v = hn::Mul(Dot3(dir, qv), inv_det);
  const VF t = hn::Mul(Dot3(e2, qv), inv_det);
  const MF finite = hn::And(hn::IsFinite(u), hn::IsFinite(v));
  u = hn::IfThenElse(finite, u, hn::Set(d, 1.0f / 3.0f));
  v = hn::IfThenElse(finite, v, hn::Set(d, 1.0f / 3.0f));
  // make_hit.
  const VF b0 = hn::Sub(hn::Sub(hn::Set(d, 1.0f), u), v);
  const V3 p = Add3(Add3(Mul3(p0, b0), Mul3(p1, u)), Mul3(p2, v));
  const V3 err = Mul3(Max3(Abs3(p0), Max3(Abs3(p1), Abs3(p2))), hn::Set(d, gamma(7)));
  V3 ng = Normalize3(Cross3(Sub3(p1, p0), Sub3(p2, p0)));
  V3 ns = ng;
  const VU shape = GatherU(s.tri_shape.data(), tri);
  const VI nb = GatherI(s.normal_base.data(), hn::BitCast(di, shape));
  const MF smooth = hn::And(m, AsMaskI(hn::Gt(nb, hn::Set(di, -1))));
  if (!hn::AllFalse(d, smooth)) {
    const VI fv = GatherI(s.first_vertex.data(), hn::BitCast(di, shape));
    const auto keep = hn::RebindMask(di, smooth);
    const VI base = hn::IfThenElseZero(keep, hn::Sub(nb, fv));
    auto normal = [&](VU vi) { return GatherPacked3(s.normals, hn::IfThenElseZero(keep, hn::Add(base, hn::BitCast(di, vi)))); };
    const V3 n = Add3(Add3(Mul3(normal(v0), b0), Mul3(normal(v1), u)), Mul3(normal(v2), v));
    const MF usable = hn::And(smooth, hn::Gt(Dot3(n, n), hn::Zero(d)));
    const V3 nn = Normalize3(n);
    ns = Select3(usable, nn, ns);
    // With vertex normals, they say which side is the front (face_forward).
    ng = Select3(hn::And(usable, hn::Lt(Dot3(ng, nn), hn::Zero(d))), Neg3(ng), ng);
  }
  h.p = Select3(m, p, h.p);
  h.p_error = Select3(m, err, h.p_error);
  h.ng = Select3(m, ng, h.ng);
  h.ns = Select3(m, ns, h.ns);
  h.t = hn::IfThenElse(m, t, h.t);
  h.shape = hn::IfThenElse(UMask(m), shape, h.shape);
}

void QuadHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, MF m, HitRecord& h) {
  const DF d;
  const VI q = hn::BitCast(DI(), hn::IfThenElseZero(UMask(m), prim));
  const V3 corner = Gather3(s.quad_corner, q), eu = Gather3(s.quad_u, q), ev = Gather3(s.quad_v, q);
  const V3 normal = Gather3(s.quad_normal, q);
  // The plane's crossing, in the parallelogram's coordinates.
  const VF t = hn::Div(Dot3(Sub3(corner, o), normal), Dot3(dir, normal));
  const V3 w = Sub3(Add3(o, Mul3(dir, t)), corner);
  const V3 n = Cross3(eu, ev);
  const VF inv = hn::Div(hn::Set(d, 1.0f), Dot3(n, n));
  VF u = hn::Mul(Dot3(Cross3(w, ev), n), inv);
  VF v = hn::Mul(Dot3(Cross3(eu, w), n), inv);
  const MF finite = hn::And(hn::IsFinite(u), hn::IsFinite(v));
  u = hn::IfThenElse(finite, u, hn::Set(d, 0.5f));
  v = hn::IfThenElse(finite, v, hn::Set(d, 0.5f));
  const V3 p = Add3(Add3(corner, Mul3(eu, u)), Mul3(ev, v));
  h.p = Select3(m, p, h.p);
  h.p_error = Select3(m, Gather3(s.quad_error, q), h.p_error);
  h.ng = Select3(m, normal, h.ng);
  h.ns = Select3(m, normal, h.ns);
  h.t = hn::IfThenElse(m, t, h.t);
  h.shape = hn::IfThenElse(UMask(m), GatherU(s.quad_shape.data(), q), h.shape);
}

void SphereHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, VF t_embree, MF m, HitRecord& h) {
  const DF d;
  const VI i = hn::BitCast(DI(), hn::IfThenElseZero(UMask(m), prim));
  const V3 c = Gather3(s.sphere_center, i);
  const VF r = GatherF(s.sphere_radius.data(), i);
  // The crossing nearer Embree's.
  const V3 f = Sub3(o, c);
  const VF a = Dot3(dir, dir), b = Dot3(f, dir);
  const V3 g = Sub3(f, Mul3(dir, hn::Div(b, a)));
  const VF disc = hn::Mul(a, hn::Sub(hn::Mul(r, r), Dot3(g, g)));
  const VF root = hn::Sqrt(StdMax(hn::Zero(d), disc));
  const VF q = hn::IfThenElse(hn::Lt(b, hn::Zero(d)), hn::Add(hn::Neg(b), root), hn::Sub(hn::Neg(b), root));
  const VF t0 = hn::Div(q, a);
  const VF t1 = hn::IfThenElse(hn::Ne(q, hn::Zero(d)), hn::Div(hn::Sub(Dot3(f, f), hn::Mul(r, r)), q), t0);
  const VF t = hn::IfThenElse(hn::Le(hn::Abs(hn::Sub(t0, t_embree)), hn::Abs(hn::Sub(t1, t_embree))), t0, t1);
  // make_hit: reproject onto the sphere.
  V3 n = Normalize3(Sub3(Add3(o, Mul3(dir, t)), c));
  const MF finite = hn::And(hn::IsFinite(n.x), hn::And(hn::IsFinite(n.y), hn::IsFinite(n.z)));
  n = Select3(finite, n, {hn::Zero(d), hn::Zero(d), hn::Set(d, 1.0f)});
  const V3 p = Add3(c, Mul3(n, r));
  h.p = Select3(m, p, h.p);
  h.p_error = Select3(m, Gather3(s.sphere_error, i), h.p_error);
  h.ng = Select3(m, n, h.ng);
  h.ns = Select3(m, n, h.ns);
  h.t = hn::IfThenElse(m, t, h.t);
  h.shape = hn::IfThenElse(UMask(m), GatherU(s.sphere_shape.data(), i), h.shape);
}

HWY_INLINE MF IsBlack(const V3& c) {
  const DF d;
  return hn::And(hn::Eq(c.x, hn::Zero(d)), hn::And(hn::Eq(c.y, hn::Zero(d)), hn::Eq(c.z, hn::Zero(d))));
}

// Emission met by a BSDF sample, MIS-weighted against light sampling
// (Scene::emitted, LightSet::pdf_area); the lanes of m only.
HWY_INLINE void AddEmission(const KernelScene& s, PathLanes& l, const Dense& at, const HitRecord& h, const V3& wo, MF m) {
  const DF d;
  const VI shape = hn::BitCast(DI(), h.shape);
  const V3 le = Gather3(s.emission, shape);
  const MF emits = hn::And(m, hn::Not(IsBlack(le)));
  if (hn::AllFalse(d, emits)) return;
  const MF facing = hn::Or(AsMask(hn::Ne(GatherBytes(s.two_sided.data(), shape), hn::Zero(DU()))),
                           hn::Gt(Dot3(wo, h.ng), hn::Zero(d)));
  const VF selection = GatherF(s.light_selection.data(), shape);
  const V3 to = Sub3(h.p, at.Get3(l.prev_p));
  const VF dist2 = Dot3(to, to);
  const VF cos_light = hn::Div(hn::Abs(Dot3(h.ng, to)), hn::Sqrt(dist2));
  const VF pdf_area = hn::Div(hn::Mul(selection, dist2), hn::Mul(cos_light, GatherF(s.light_area.data(), shape)));
  const MF is_light = hn::And(hn::Gt(selection, hn::Zero(d)), hn::Gt(cos_light, hn::Zero(d)));
  const VF light_pdf = hn::IfThenElseZero(is_light, pdf_area);
  const MF delta = AsMask(hn::Ne(at.GetU(l.delta), hn::Zero(DU())));
  const VF w = hn::IfThenElse(delta, hn::Set(d, 1.0f), PowerHeuristic(at.GetF(l.bsdf_pdf), light_pdf));
  const V3 add = Mul3(Mul3(at.Get3(l.beta), le), w);
  at.Put3(l.acc, Add3(at.Get3(l.acc), add), hn::And(emits, facing));
}

// Russian roulette on the eta-free throughput (roulette_throughput), its
// number drawn every bounce; the lanes of m. Returns the lanes it ends.
HWY_INLINE MF RussianRoulette(const PathSettings& settings, PathLanes& l, const Dense& at, MF m) {
  const DF d;
  const DI di;
  LaneSampler sampler = at.Sampler(l);
  const VF u_rr = sampler.Next1D();
  at.PutU(l.dim, sampler.dim(), m);
  const VI depth = hn::BitCast(di, at.GetU(l.depth));
  const MF roulette = hn::And(m, AsMaskI(hn::Not(hn::Lt(depth, hn::Set(di, int32_t(settings.rr_depth))))));
  if (hn::AllFalse(d, roulette)) return roulette;
  const V3 seen = at.Get3(roulette_throughput(settings, l.beta, l.rr));
  const VF survive = StdMin(hn::Set(d, kMaxSurvival), StdMax(seen.x, StdMax(seen.y, seen.z)));
  const MF killed = hn::And(roulette, hn::Or(hn::Not(hn::Gt(survive, hn::Zero(d))), hn::Ge(u_rr, survive)));
  const MF scaled = hn::AndNot(killed, roulette);
  const VF inv = hn::Div(hn::Set(d, 1.0f), survive);
  at.Put3(l.beta, Mul3(at.Get3(l.beta), inv), scaled);
  at.Put3(l.rr, Mul3(at.Get3(l.rr), inv), scaled);
  return killed;
}

// The lanes of m: camera segments at a diffuse or glossy hit, one slot each.
// Returns their roles: ended at max_depth, or shading.
HWY_INLINE VU FirstBounce(const KernelScene& s, const PathSettings& settings, PathLanes& l, const Dense& at,
                          const HitRecord& h, const V3& wo, MF m, VU shade_role, VU role) {
  const DF d;
  const DU du;
  const DI di;
  const VI shape = hn::BitCast(di, h.shape);
  const V3 le = Gather3(s.emission, shape);
  const MF facing = hn::Or(AsMask(hn::Ne(GatherBytes(s.two_sided.data(), shape), hn::Zero(du))),
                           hn::Gt(Dot3(wo, h.ng), hn::Zero(d)));
  const V3 beta = at.Get3(l.beta);
  at.Put3(l.acc, Add3(at.Get3(l.acc), Mul3(beta, le)), hn::And(hn::And(m, facing), hn::Not(IsBlack(le))));
  const VI depth = hn::BitCast(di, at.GetU(l.depth));
  const MF too_deep = hn::And(m, AsMaskI(hn::Not(hn::Lt(depth, hn::Set(di, int32_t(settings.max_depth))))));
  const MF expand = hn::AndNot(too_deep, m);
  // The continuation's sample index is the sample's slot: index * split + slot.
#if HWY_TARGET == HWY_SCALAR
  if (!hn::AllFalse(d, expand)) l.index[at.i] = l.index[at.i] * settings.split + l.slot[at.i];
#else
  if (!hn::AllFalse(d, expand)) {
    const D64 d64;
    const Wide index = LoadWide(l.index.data() + at.i);
    const Wide slot = PromoteWide(at.GetU(l.slot));
    const Wide keep = PromoteWide(hn::VecFromMask(du, UMask(expand)));
    StoreMasked(hn::Add(Mul64(index.lo, settings.split), slot.lo), hn::Ne(keep.lo, hn::Zero(d64)), d64,
                     l.index.data() + at.i);
    StoreMasked(hn::Add(Mul64(index.hi, settings.split), slot.hi), hn::Ne(keep.hi, hn::Zero(d64)), d64,
                     l.index.data() + at.i + hn::Lanes(d64));
  }
#endif
  at.Put3(l.beta, Mul3(beta, hn::Set(d, 1.0f / 1.0f)), expand);  // 1 / budget of the throughput, budget 1
  at.PutU(l.chain, hn::Zero(du), expand);
  role = hn::IfThenElse(UMask(too_deep), hn::Set(du, kRoleEnded), role);
  return hn::IfThenElse(UMask(expand), shade_role, role);
}

void Hits(const KernelScene& s, const PathSettings& settings, PathLanes& l, uint32_t n, LaneLists& lists) {
  const DF d;
  const DU du;
  const size_t N = hn::Lanes(d);
  const VU kind_role[5] = {
      hn::Set(du, s.single_quad_light ? kRoleDiffuse : kRoleScalarShade),  // Diffuse
      hn::Set(du, kRoleSpecular),                                          // Conductor
      hn::Set(du, s.single_quad_light ? kRoleGlossy : kRoleScalarShade),   // RoughConductor
      hn::Set(du, kRoleSpecular),                                          // Dielectric
      hn::Set(du, kRoleScalarShade),                                       // Other
  };
  for (uint32_t i = 0; i < n; i += uint32_t(N)) {
    const Dense at{i};
    // Lanes past n are free: whatever they hold is not a hit.
    const MF live = hn::FirstN(d, n - i);
    const VU prim = at.GetU(l.prim);
    const MF hit = hn::And(live, AsMask(hn::Ne(prim, hn::Set(du, kNoHit))));
    const MF chain = AsMask(hn::Ne(at.GetU(l.chain), hn::Zero(du)));
    VU role = hn::Set(du, kRoleMiss);
    if (!hn::AllFalse(d, hit)) {
      const VU type = at.GetU(l.type);
      const V3 o = at.Get3(l.o), dir = at.Get3(l.d);
      HitRecord h{o, o, o, o, hn::Zero(d), hn::Zero(du)};
      auto of_type = [&](GeometryType g) { return hn::And(hit, AsMask(hn::Eq(type, hn::Set(du, uint32_t(g))))); };
      const MF tri = of_type(GeometryType::Triangles), quad = of_type(GeometryType::Quads),
               sphere = of_type(GeometryType::Spheres);
      if (!hn::AllFalse(d, tri)) TriangleHits(s, prim, o, dir, tri, h);
      if (!hn::AllFalse(d, quad)) QuadHits(s, prim, o, dir, quad, h);
      if (!hn::AllFalse(d, sphere)) SphereHits(s, prim, o, dir, at.GetF(l.t_hit), sphere, h);
      at.Put3(l.p, h.p, hit);
      at.Put3(l.p_error, h.p_error, hit);
      at.Put3(l.ng, h.ng, hit);
      at.Put3(l.ns, h.ns, hit);
      at.PutF(l.t_hit, h.t, hit);
      at.PutU(l.shape, h.shape, hit);
      // Past the first bounce: emission there, and Russian roulette.
      const MF bounce = hn::AndNot(chain, hit);
      MF ended = hn::Lt(hn::Zero(d), hn::Zero(d));
      if (!hn::AllFalse(d, bounce)) {
        AddEmission(s, l, at, h, Neg3(dir), bounce);
        ended = RussianRoulette(settings, l, at, bounce);
      }
      // The role by material kind.
      const VU kind = GatherBytes(s.kind.data(), hn::BitCast(DI(), h.shape));
      VU shade_role = kind_role[4];
      for (uint32_t k = 0; k < 4; ++k)
        shade_role = hn::IfThenElse(hn::Eq(kind, hn::Set(du, k)), kind_role[k], shade_role);
      VU hit_role = hn::IfThenElse(UMask(bounce), hn::IfThenElse(UMask(ended), hn::Set(du, kRoleEnded), shade_role),
                                   hn::Set(du, kRoleChain));
      // The camera segment's first diffuse or glossy hit with one first-bounce
      // ray (split 1, or one slot of a dielectric's share): PathBatch's
      // chain_hit and expand_at_first_bounce without new lanes. Emission seen
      // directly counts in full; the lane becomes the slot's continuation.
      const MF simple = hn::And(hn::And(chain, hit), hn::And(AsMask(hn::Eq(at.GetU(l.slots), hn::Set(du, 1u))),
                                                             AsMask(hn::Or(hn::Eq(kind, hn::Set(du, uint32_t(MaterialKind::Diffuse))),
                                                                           hn::Eq(kind, hn::Set(du, uint32_t(MaterialKind::RoughConductor)))))));
      if (!hn::AllFalse(d, simple)) hit_role = FirstBounce(s, settings, l, at, h, Neg3(dir), simple, shade_role, hit_role);
      role = hn::IfThenElse(UMask(hit), hit_role, role);
    }
    at.PutU(l.role, role, live);
    const VI lanes = at.Lanes();
    auto is = [&](LaneRole r) { return hn::And(live, AsMask(hn::Eq(role, hn::Set(du, r)))); };
    Append(lists.scalar, lists.scalar_count, lanes, hn::Or(is(kRoleMiss), is(kRoleChain)));
    Append(lists.diffuse, lists.diffuse_count, lanes, is(kRoleDiffuse));
    Append(lists.specular, lists.specular_count, lanes, is(kRoleSpecular));
    Append(lists.glossy, lists.glossy_count, lanes, is(kRoleGlossy));
    Append(lists.scalar_shade, lists.scalar_shade_count, lanes, is(kRoleScalarShade));
  }
}

// --- Shading -----------------------------------------------------------------------

// The shading frame at a hit, with wo in it (shading_point in common.h).
struct VShading {
  VFrame frame;
  V3 wo;  // local
};
HWY_INLINE VShading ShadingPoint(const V3& wo_world, const V3& ng, const V3& ns) {
  const DF d;
  const MF front = hn::Gt(Dot3(wo_world, ng), hn::Zero(d));
  const MF agree = hn::Not(hn::Xor(hn::Gt(Dot3(wo_world, ns), hn::Zero(d)), front));
  VShading sp;
  sp.frame = MakeFrame(Select3(agree, ns, ng));
  sp.wo = sp.frame.ToLocal(wo_world);
  return sp;
}

// The next ray of the lanes of m: throughput, the vertex for MIS, the origin
// (spawn_ray); the other lanes of `at` end.
template <typename At>
HWY_INLINE void ContinuePath(PathLanes& l, const At& at, MF live, MF m, const V3& p, const V3& p_error, const V3& ng,
                         const VShading& sp, const V3& wi, const V3& weight_eta, const V3& weight, VF pdf,
                         bool delta) {
  const DF d;
  at.PutU(l.role, hn::Set(DU(), kRoleEnded), hn::AndNot(m, live));
  if (hn::AllFalse(d, m)) return;
  at.Put3(l.beta, Mul3(at.Get3(l.beta), weight_eta), m);
  at.Put3(l.rr, Mul3(at.Get3(l.rr), weight), m);
  at.PutU(l.depth, hn::Add(at.GetU(l.depth), hn::Set(DU(), 1u)), m);
  at.Put3(l.prev_p, p, m);
  at.Put3(l.side, Select3(hn::Gt(sp.wo.z, hn::Zero(d)), sp.frame.n, Neg3(sp.frame.n)), m);
  at.PutF(l.bsdf_pdf, pdf, m);
  at.PutU(l.delta, hn::Set(DU(), delta ? 1u : 0u), m);
  at.Put3(l.o, OffsetRayOrigin(p, p_error, ng, wi), m);
  at.Put3(l.d, wi, m);
}

// A diffuse or glossy vertex of a scene with a single quad light: next-event
// estimation (prepare_direct with sample_area's quad) and a BSDF sample
// (sample_direction), for the material lanes `mat`.
template <typename Mat, typename At>
void ShadeAt(const KernelScene& s, const PathSettings& settings, PathLanes& l, const At& at, MF live, const Mat& mat,
             ShadowSink& shadows) {
  const DF d;
  const DU du;
  const DI di;
  const KernelScene::QuadLight& light = s.light;
  const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  const V3 p = at.Get3(l.p), p_error = at.Get3(l.p_error), ng = at.Get3(l.ng);
  const V3 wo_world = Neg3(at.Get3(l.d));
  const VShading sp = ShadingPoint(wo_world, ng, at.Get3(l.ns));
  const VI depth = hn::BitCast(di, at.GetU(l.depth));
  const MF room = hn::And(live, AsMaskI(hn::Lt(depth, hn::Set(di, int32_t(settings.max_depth)))));
  LaneSampler sampler = at.Sampler(l);

  // Light the vertex directly, unless the path is already as long as allowed.
  if (!hn::AllFalse(d, room)) {
    sampler.Skip(1);  // u_select: one light, nothing to choose
    VF ux, uy;
    sampler.Next2D(&ux, &uy);
    const V3 ln = Splat3(light.normal);
    const V3 wo2 = sp.frame.ToWorld(sp.wo);
    const V3 y = Add3(Add3(Splat3(light.corner), Mul3(Splat3(light.edge_u), ux)), Mul3(Splat3(light.edge_v), uy));
    const V3 to = Sub3(y, p);
    const VF dist2 = Dot3(to, to);
    const VF dist = hn::Sqrt(dist2);
    const V3 wi = Div3(to, dist);
    const VF cos_light = Dot3(Neg3(wi), ln);
    MF ok = hn::And(room, hn::Gt(dist2, zero));
    if (!light.two_sided) ok = hn::And(ok, hn::Gt(cos_light, zero));
    ok = hn::And(ok, hn::Ne(cos_light, zero));
    const VF pdf = hn::Div(dist2, hn::Mul(hn::Abs(cos_light), hn::Set(d, light.area)));
    ok = hn::And(ok, hn::Gt(pdf, zero));
    // geometric_side_ok(hit, wo, wi, reflection)
    ok = hn::And(ok, hn::Gt(hn::Mul(Dot3(wo2, ng), Dot3(wi, ng)), zero));
    V3 f;
    VF bsdf_pdf;
    mat.Eval(sp.wo, sp.frame.ToLocal(wi), &f, &bsdf_pdf);
    ok = hn::And(ok, hn::Not(IsBlack(f)));
    if (!hn::AllFalse(d, ok)) {
      const V3 target = OffsetRayOrigin(y, Splat3(light.error), ln, Neg3(wi));
      const V3 origin = OffsetRayOrigin(p, p_error, ng, Sub3(target, p));
      const V3 dir = Sub3(target, origin);
      const VF weight = PowerHeuristic(pdf, bsdf_pdf);
      const V3 radiance = Splat3({light.radiance.r, light.radiance.g, light.radiance.b});
      const V3 value = Mul3(Mul3(f, radiance), hn::Div(weight, pdf));
      at.Put3(l.nee, Mul3(at.Get3(l.beta), value), ok);
      const size_t c = shadows.count;
      const Packer pack(ok);
      pack.Store(hn::BitCast(du, at.Lanes()), du, shadows.owner + c);
      pack.Store(origin.x, d, shadows.ox + c);
      pack.Store(origin.y, d, shadows.oy + c);
      pack.Store(origin.z, d, shadows.oz + c);
      pack.Store(dir.x, d, shadows.dx + c);
      pack.Store(dir.y, d, shadows.dy + c);
      pack.Store(dir.z, d, shadows.dz + c);
      shadows.count += pack.Store(one, d, shadows.t_far + c);
    }
  }

  // Sample the next direction from the BSDF (one lobe: u_lobe is not used).
  sampler.Skip(1);
  VF ux, uy;
  sampler.Next2D(&ux, &uy);
  at.PutU(l.dim, sampler.dim(), live);
  V3 wi, weight;
  VF pdf;
  MF next = hn::And(room, mat.Sample(sp.wo, ux, uy, &wi, &weight, &pdf));
  const V3 wi_world = sp.frame.ToWorld(wi);
  next = hn::And(next, hn::Gt(hn::Mul(Dot3(wo_world, ng), Dot3(wi_world, ng)), zero));
  // Reflection: eta_ratio 1, so the weight times 1.
  ContinuePath(l, at, live, next, p, p_error, ng, sp, wi_world, Mul3(weight, one), weight, pdf, false);
}

template <typename At>
void ShadeNonSpecularAt(const KernelScene& s, const PathSettings& settings, PathLanes& l, const At& at, MF live,
                        LaneRole role, ShadowSink& shadows) {
  const VI shape = hn::BitCast(DI(), at.GetU(l.shape));
  const V3 reflectance = Gather3(s.albedo, shape);
  if (role == kRoleDiffuse) ShadeAt(s, settings, l, at, live, DiffuseLanes{reflectance}, shadows);
  else ShadeAt(s, settings, l, at, live, GgxLanes{reflectance, GatherF(s.alpha.data(), shape)}, shadows);
}

void ShadeNonSpecular(const KernelScene& s, const PathSettings& settings, PathLanes& l, uint32_t role,
                      const uint32_t* list, uint32_t count, uint32_t dense_n, ShadowSink& shadows) {
  const DF d;
  const DU du;
  const size_t N = hn::Lanes(d);
  if (list) {
    const uint32_t scratch = uint32_t(l.role.size() - 1);
    for (uint32_t e = 0; e < count; e += uint32_t(N))
      ShadeNonSpecularAt(s, settings, l, ListedAt(list, e, scratch), hn::FirstN(d, count - e), LaneRole(role),
                         shadows);
    return;
  }
  for (uint32_t i = 0; i < dense_n; i += uint32_t(N)) {
    const Dense at{i};
    const MF live = hn::And(hn::FirstN(d, dense_n - i), AsMask(hn::Eq(at.GetU(l.role), hn::Set(du, role))));
    if (!hn::AllFalse(d, live)) ShadeNonSpecularAt(s, settings, l, at, live, LaneRole(role), shadows);
  }
}

// Fresnel reflectance of a smooth dielectric (fresnel_dielectric in core/fresnel.h).
HWY_INLINE VF FresnelDielectric(VF cos_i, VF eta_i, VF eta_t) {
  const DF d;
  const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  cos_i = StdMin(one, StdMax(zero, cos_i));
  const VF eta = hn::Div(eta_i, eta_t);
  const VF sin2_t = hn::Mul(hn::Mul(eta, eta), StdMax(zero, hn::Sub(one, hn::Mul(cos_i, cos_i))));
  const VF cos_t = SafeSqrt(hn::Sub(one, sin2_t));
  const VF r_parl = hn::Div(hn::Sub(hn::Mul(eta_t, cos_i), hn::Mul(eta_i, cos_t)),
                            hn::Add(hn::Mul(eta_t, cos_i), hn::Mul(eta_i, cos_t)));
  const VF r_perp = hn::Div(hn::Sub(hn::Mul(eta_i, cos_i), hn::Mul(eta_t, cos_t)),
                            hn::Add(hn::Mul(eta_i, cos_i), hn::Mul(eta_t, cos_t)));
  const VF f = hn::Mul(hn::Set(d, 0.5f), hn::Add(hn::Mul(r_parl, r_parl), hn::Mul(r_perp, r_perp)));
  return hn::IfThenElse(hn::Ge(sin2_t, one), one, f);
}

void ShadeSpecular(const KernelScene& s, const PathSettings& settings, PathLanes& l, const uint32_t* list,
                   uint32_t count) {
  const DF d;
  const DU du;
  const DI di;
  const size_t N = hn::Lanes(d);
  const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  const uint32_t scratch = uint32_t(l.role.size() - 1);
  for (uint32_t e = 0; e < count; e += uint32_t(N)) {
    const Listed at = ListedAt(list, e, scratch);
    const MF live = hn::FirstN(d, count - e);
    const V3 p = at.Get3(l.p), p_error = at.Get3(l.p_error), ng = at.Get3(l.ng);
    const V3 wo_world = Neg3(at.Get3(l.d));
    const VShading sp = ShadingPoint(wo_world, ng, at.Get3(l.ns));
    const VI shape = hn::BitCast(di, at.GetU(l.shape));
    const VI depth = hn::BitCast(di, at.GetU(l.depth));
    const MF room = AsMaskI(hn::Lt(depth, hn::Set(di, int32_t(settings.max_depth))));
    LaneSampler sampler = at.Sampler(l);
    const VF u_lobe = sampler.Next1D();
    sampler.Skip(2);  // a delta lobe takes no direction sample
    at.PutU(l.dim, sampler.dim(), live);
    const V3 wo = sp.wo;
    const V3 reflected{hn::Neg(wo.x), hn::Neg(wo.y), wo.z};
    const MF dielectric = AsMask(hn::Eq(GatherBytes(s.kind.data(), shape), hn::Set(du, uint32_t(MaterialKind::Dielectric))));
    // Conductor::sample: the mirror direction, Schlick's Fresnel.
    const V3 f0 = Gather3(s.albedo, shape);
    const VF m = StdMin(one, StdMax(zero, hn::Sub(one, hn::Abs(wo.z))));
    const VF m5 = hn::Mul(hn::Mul(hn::Mul(m, m), hn::Mul(m, m)), m);
    V3 weight = Add3(f0, Mul3(Sub3(Splat3({1, 1, 1}), f0), m5));
    V3 wi = reflected;
    VF pdf = one;
    VF eta_ratio = one;
    MF transmit = hn::Lt(zero, zero);  // none yet
    if (!hn::AllFalse(d, dielectric)) {
      // Dielectric::sample: reflect with probability F, refract otherwise.
      const MF front = hn::Gt(wo.z, zero);
      const VF interior = GatherF(s.interior_ior.data(), shape), exterior = GatherF(s.exterior_ior.data(), shape);
      const VF eta_o = hn::IfThenElse(front, exterior, interior), eta_other = hn::IfThenElse(front, interior, exterior);
      const VF fresnel = FresnelDielectric(hn::Abs(wo.z), eta_o, eta_other);
      // refract(wo, n, eta_other / eta_o) with n = (0, 0, +-1).
      const V3 nrm{zero, zero, hn::IfThenElse(front, one, hn::Set(d, -1.0f))};
      const VF eta = hn::Div(eta_other, eta_o);
      const VF cos_i = Dot3(nrm, wo);
      const VF sin2_t = hn::Div(StdMax(zero, hn::Sub(one, hn::Mul(cos_i, cos_i))), hn::Mul(eta, eta));
      const MF tir = hn::Or(hn::Ge(fresnel, one), hn::Ge(sin2_t, one));
      const VF cos_t = SafeSqrt(hn::Sub(one, sin2_t));
      const V3 refracted = Add3(Div3(Neg3(wo), eta), Mul3(nrm, hn::Sub(hn::Div(cos_i, eta), cos_t)));
      const MF pick_refract = hn::And(hn::Not(tir), hn::Ge(u_lobe, fresnel));
      // Weight over choice probability: F / F and (1 - F) / (1 - F); under TIR 1 / 1.
      const VF share = hn::IfThenElse(tir, one, hn::IfThenElse(pick_refract, hn::Sub(one, fresnel), fresnel));
      const VF w = hn::Mul(share, hn::Div(one, share));
      weight = Select3(dielectric, {w, w, w}, weight);
      wi = Select3(hn::And(dielectric, pick_refract), refracted, wi);
      pdf = hn::IfThenElse(dielectric, share, pdf);
      eta_ratio = hn::IfThenElse(hn::And(dielectric, pick_refract), hn::Div(eta_o, eta_other), eta_ratio);
      transmit = hn::And(dielectric, pick_refract);
    }
    const V3 wi_world = sp.frame.ToWorld(wi);
    // geometric_side_ok: refraction crosses the geometric surface, reflection does not.
    const VF ab = hn::Mul(Dot3(wo_world, ng), Dot3(wi_world, ng));
    const MF side_ok = hn::Or(hn::And(transmit, hn::Lt(ab, zero)), hn::And(hn::Not(transmit), hn::Gt(ab, zero)));
    const MF next = hn::And(hn::And(room, live), hn::And(hn::Ne(wo.z, zero), side_ok));
    const VF eta_factor = settings.eta_scaling ? hn::Mul(eta_ratio, eta_ratio) : one;
    ContinuePath(l, at, live, next, p, p_error, ng, sp, wi_world, Mul3(weight, eta_factor), weight, pdf, true);
  }
}

// --- The ray queue's sort -----------------------------------------------------------

void RayKeys(const RayArrays& r, size_t n, Vec3 lo, float scale, uint32_t* keys) {
  const DF d;
  const DU du;
  const DI di;
  const size_t N = hn::Lanes(d);
  const VF zero = hn::Zero(d), top = hn::Set(d, 3.0f), s = hn::Set(d, scale);
  // The 2 bits of a cell index spread to every third bit (Morton order).
  auto cell = [&](const float* o, float l, size_t i) {
    const VF c = StdMin(top, StdMax(zero, hn::Mul(hn::Sub(hn::LoadU(d, o + i), hn::Set(d, l)), s)));
    const VU v = hn::BitCast(du, hn::ConvertTo(di, c));
    return hn::Or(hn::And(v, hn::Set(du, 1u)), hn::ShiftLeft<2>(hn::And(v, hn::Set(du, 2u))));
  };
  auto negative = [&](const float* v, size_t i) { return Flag(hn::Lt(hn::LoadU(d, v + i), zero)); };
  for (size_t i = 0; i < n; i += N) {
    const VU octant = hn::Or(negative(r.dx, i), hn::Or(hn::ShiftLeft<1>(negative(r.dy, i)), hn::ShiftLeft<2>(negative(r.dz, i))));
    const VU m = hn::Or(cell(r.ox, lo.x, i), hn::Or(hn::ShiftLeft<1>(cell(r.oy, lo.y, i)), hn::ShiftLeft<2>(cell(r.oz, lo.z, i))));
    hn::StoreU(hn::Or(hn::ShiftLeft<6>(octant), m), du, keys + i);
  }
}

void GatherRays(const RayArrays& r, const uint32_t* order, size_t n, float* const* out) {
  const DF d;
  const DU du;
  const size_t N = hn::Lanes(d);
  const float* in[7] = {r.ox, r.oy, r.oz, r.dx, r.dy, r.dz, r.t_far};
  for (size_t j = 0; j < n; j += N) {
    const VI idx = hn::BitCast(DI(), hn::LoadU(du, order + j));
    for (int k = 0; k < 6; ++k) hn::StoreU(hn::GatherIndex(d, in[k], idx), d, out[k] + j);
    hn::StoreU(r.t_far ? hn::GatherIndex(d, r.t_far, idx) : hn::Set(d, kInf), d, out[6] + j);
  }
}

int64_t Target() { return HWY_TARGET; }

void SamplerDraws(const uint64_t* key, const uint64_t* index, const uint32_t* dim, size_t n, float* u, float* x,
                  float* y) {
  const DF d;
  const size_t N = hn::Lanes(d);
  for (size_t i = 0; i < n; i += N) {
    const VI idx = hn::Iota(DI(), int32_t(i));
    const VU dims = GatherU(dim, idx);
    LaneSampler a(GatherWide(key, idx), GatherWide(index, idx), dims);
    hn::StoreU(a.Next1D(), d, u + i);
    LaneSampler b(GatherWide(key, idx), GatherWide(index, idx), dims);
    VF vx, vy;
    b.Next2D(&vx, &vy);
    hn::StoreU(vx, d, x + i);
    hn::StoreU(vy, d, y + i);
  }
}

}  // namespace snell::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace snell {

HWY_EXPORT(CameraRays);
HWY_EXPORT(Hits);
HWY_EXPORT(ShadeNonSpecular);
HWY_EXPORT(ShadeSpecular);
HWY_EXPORT(RayKeys);
HWY_EXPORT(GatherRays);
HWY_EXPORT(Target);
HWY_EXPORT(SamplerDraws);

void kernel_camera_rays(const Camera& camera, PathLanes& lanes, uint32_t first, uint32_t n) {
  HWY_DYNAMIC_DISPATCH(CameraRays)(camera, lanes, first, n);
}
void kernel_hits(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes, uint32_t n,
                 LaneLists& lists) {
  HWY_DYNAMIC_DISPATCH(Hits)(scene, settings, lanes, n, lists);
}
void kernel_shade_nonspecular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes, LaneRole role,
                              const uint32_t* list, uint32_t count, uint32_t dense_n, ShadowSink& shadows) {
  HWY_DYNAMIC_DISPATCH(ShadeNonSpecular)(scene, settings, lanes, uint32_t(role), list, count, dense_n, shadows);
}
void kernel_shade_specular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                           const uint32_t* list, uint32_t count) {
  HWY_DYNAMIC_DISPATCH(ShadeSpecular)(scene, settings, lanes, list, count);
}
void kernel_ray_keys(const RayArrays& rays, size_t n, Vec3 lo, float cells_per_unit, uint32_t* keys) {
  HWY_DYNAMIC_DISPATCH(RayKeys)(rays, n, lo, cells_per_unit, keys);
}
void kernel_gather_rays(const RayArrays& rays, const uint32_t* order, size_t n, float* const* out) {
  HWY_DYNAMIC_DISPATCH(GatherRays)(rays, order, n, out);
}

const char* kernel_target() { return hwy::TargetName(HWY_DYNAMIC_DISPATCH(Target)()); }

std::vector<int64_t> kernel_targets() { return hwy::SupportedAndGeneratedTargets(); }

void kernel_sampler_draws(const uint64_t* key, const uint64_t* index, const uint32_t* dim, size_t n, float* u,
                          float* x, float* y) {
  HWY_DYNAMIC_DISPATCH(SamplerDraws)(key, index, dim, n, u, x, y);
}

}  // namespace snell
#endif  // HWY_ONCE
