// Vector versions of the renderer's scalar helpers (math.h, sampler.h,
// sampling.h, hit.h) for Highway's dynamic dispatch: included once per target
// by the kernels' translation unit (integrators/path_kernels.cpp).
//
// Every function here performs the same IEEE operations in the same order as
// its scalar original, and no fused multiply-add (the build has
// -ffp-contract=off, and MulAdd is never called): a lane's result is therefore
// bit for bit the scalar one, on every target (AVX-512, AVX2, SSE4, the
// portable fallback). There are no approximations (no rcp, no rsqrt) and no
// reductions across lanes.

// Highway's per-target include guard.
#if defined(SNELL_CORE_SIMD_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef SNELL_CORE_SIMD_INL_H_
#undef SNELL_CORE_SIMD_INL_H_
#else
#define SNELL_CORE_SIMD_INL_H_
#endif

#include <hwy/highway.h>

#include "core/math.h"
#include "core/sampler.h"

HWY_BEFORE_NAMESPACE();
namespace snell::HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DF = hn::ScalableTag<float>;
using DU = hn::RebindToUnsigned<DF>;
using DI = hn::RebindToSigned<DF>;
using D64 = hn::Repartition<uint64_t, DU>;
using VF = hn::Vec<DF>;
using VU = hn::Vec<DU>;
using VI = hn::Vec<DI>;
using V64 = hn::Vec<D64>;
using MF = hn::Mask<DF>;

// std::min and std::max exactly, NaN included (std::min(a, b) is b < a ? b : a):
// the vector min and max instructions treat NaN by position, and differently
// per target.
HWY_INLINE VF StdMin(VF a, VF b) { return hn::IfThenElse(hn::Lt(b, a), b, a); }
HWY_INLINE VF StdMax(VF a, VF b) { return hn::IfThenElse(hn::Lt(a, b), b, a); }

// --- Vectors of Vec3 and Rgb -----------------------------------------------------

struct V3 {
  VF x, y, z;
};

HWY_INLINE V3 Splat3(Vec3 v) {
  const DF d;
  return {hn::Set(d, v.x), hn::Set(d, v.y), hn::Set(d, v.z)};
}
HWY_INLINE V3 Add3(const V3& a, const V3& b) { return {hn::Add(a.x, b.x), hn::Add(a.y, b.y), hn::Add(a.z, b.z)}; }
HWY_INLINE V3 Sub3(const V3& a, const V3& b) { return {hn::Sub(a.x, b.x), hn::Sub(a.y, b.y), hn::Sub(a.z, b.z)}; }
HWY_INLINE V3 Mul3(const V3& a, VF s) { return {hn::Mul(a.x, s), hn::Mul(a.y, s), hn::Mul(a.z, s)}; }
HWY_INLINE V3 Mul3(const V3& a, const V3& b) { return {hn::Mul(a.x, b.x), hn::Mul(a.y, b.y), hn::Mul(a.z, b.z)}; }
HWY_INLINE V3 Neg3(const V3& a) { return {hn::Neg(a.x), hn::Neg(a.y), hn::Neg(a.z)}; }
HWY_INLINE V3 Abs3(const V3& a) { return {hn::Abs(a.x), hn::Abs(a.y), hn::Abs(a.z)}; }
HWY_INLINE V3 Max3(const V3& a, const V3& b) { return {StdMax(a.x, b.x), StdMax(a.y, b.y), StdMax(a.z, b.z)}; }
HWY_INLINE V3 Select3(MF m, const V3& a, const V3& b) {
  return {hn::IfThenElse(m, a.x, b.x), hn::IfThenElse(m, a.y, b.y), hn::IfThenElse(m, a.z, b.z)};
}
// dot(a, b) = a.x * b.x + a.y * b.y + a.z * b.z, left to right as in math.h.
HWY_INLINE VF Dot3(const V3& a, const V3& b) {
  return hn::Add(hn::Add(hn::Mul(a.x, b.x), hn::Mul(a.y, b.y)), hn::Mul(a.z, b.z));
}
HWY_INLINE V3 Cross3(const V3& a, const V3& b) {
  return {hn::Sub(hn::Mul(a.y, b.z), hn::Mul(a.z, b.y)), hn::Sub(hn::Mul(a.z, b.x), hn::Mul(a.x, b.z)),
          hn::Sub(hn::Mul(a.x, b.y), hn::Mul(a.y, b.x))};
}
// a / s is a * (1 / s) in math.h.
HWY_INLINE V3 Div3(const V3& a, VF s) { return Mul3(a, hn::Div(hn::Set(DF(), 1.0f), s)); }
HWY_INLINE V3 Normalize3(const V3& a) { return Div3(a, hn::Sqrt(Dot3(a, a))); }
HWY_INLINE VF MaxComponent3(const V3& a) { return StdMax(a.x, StdMax(a.y, a.z)); }

HWY_INLINE V3 Load3(const float* x, const float* y, const float* z, size_t i) {
  const DF d;
  return {hn::Load(d, x + i), hn::Load(d, y + i), hn::Load(d, z + i)};
}
HWY_INLINE void Store3(const V3& v, float* x, float* y, float* z, size_t i) {
  const DF d;
  hn::Store(v.x, d, x + i);
  hn::Store(v.y, d, y + i);
  hn::Store(v.z, d, z + i);
}
HWY_INLINE V3 Gather3(const float* x, const float* y, const float* z, VI idx) {
  const DF d;
  return {hn::GatherIndex(d, x, idx), hn::GatherIndex(d, y, idx), hn::GatherIndex(d, z, idx)};
}
HWY_INLINE void Scatter3(const V3& v, float* x, float* y, float* z, VI idx) {
  const DF d;
  hn::ScatterIndex(v.x, d, x, idx);
  hn::ScatterIndex(v.y, d, y, idx);
  hn::ScatterIndex(v.z, d, z, idx);
}
// Three floats per element (x y z x y z ...) at element indices idx.
HWY_INLINE V3 GatherPacked3(const float* base, VI idx) {
  const DF d;
  const DI di;
  const VI i3 = hn::Mul(idx, hn::Set(di, 3));
  return {hn::GatherIndex(d, base, i3), hn::GatherIndex(d, base + 1, i3), hn::GatherIndex(d, base + 2, i3)};
}
#if HWY_TARGET == HWY_AVX2
// Lane k's first three floats of rows[k] (four floats each), as three vectors:
// a transpose, which moves bits and computes nothing.
HWY_INLINE V3 TransposeRows3(const __m128* rows) {
  // Lanes k and k + 4 share a register: the 128-bit halves transpose separately.
  auto pair = [&](int k) { return _mm256_insertf128_ps(_mm256_castps128_ps256(rows[k]), rows[k + 4], 1); };
  const __m256 a0 = pair(0), a1 = pair(1), a2 = pair(2), a3 = pair(3);
  const __m256 xy01 = _mm256_unpacklo_ps(a0, a1), xy23 = _mm256_unpacklo_ps(a2, a3);  // x0 x1 y0 y1 | x4 x5 y4 y5 ...
  const __m256 zw01 = _mm256_unpackhi_ps(a0, a1), zw23 = _mm256_unpackhi_ps(a2, a3);
  return {VF{_mm256_shuffle_ps(xy01, xy23, _MM_SHUFFLE(1, 0, 1, 0))},
          VF{_mm256_shuffle_ps(xy01, xy23, _MM_SHUFFLE(3, 2, 3, 2))},
          VF{_mm256_shuffle_ps(zw01, zw23, _MM_SHUFFLE(1, 0, 1, 0))}};
}
#endif

// GatherPacked3 from an array that stays readable one float past its last
// element (the scene's triangle vertices: Scene pads them for Embree's
// 16-byte loads). On AVX2, whose gathers AMD's cores run as a load per lane
// with a long latency (perf put TriangleHits' samples after its gathers, AMD
// EPYC), each element is one 16-byte load and the eight are transposed; the
// values are the same bits either way.
HWY_INLINE V3 GatherPacked3Padded(const float* base, VI idx) {
#if HWY_TARGET == HWY_AVX2
  alignas(32) int32_t i[8];
  hn::Store(idx, DI(), i);
  __m128 rows[8];
  for (int k = 0; k < 8; ++k) rows[k] = _mm_loadu_ps(base + 3 * size_t(uint32_t(i[k])));
  return TransposeRows3(rows);
#else
  return GatherPacked3(base, idx);
#endif
}

// --- Float bits (math.h) ----------------------------------------------------------

// next_float_up / next_float_down: the adjacent float, -0 taken as +0, and the
// infinity in the direction of travel kept.
HWY_INLINE VF NextFloatUp(VF v) {
  const DF d;
  const DU du;
  const VF z = hn::IfThenElse(hn::Eq(v, hn::Zero(d)), hn::Zero(d), v);  // -0 -> +0
  const VU bits = hn::BitCast(du, z);
  const VU one = hn::Set(du, 1u);
  const VU up = hn::IfThenElse(hn::RebindMask(du, hn::Ge(z, hn::Zero(d))), hn::Add(bits, one), hn::Sub(bits, one));
  const MF keep = hn::Eq(v, hn::Set(d, kInf));
  return hn::IfThenElse(keep, v, hn::BitCast(d, up));
}
HWY_INLINE VF NextFloatDown(VF v) {
  const DF d;
  const DU du;
  const VF z = hn::IfThenElse(hn::Eq(v, hn::Zero(d)), hn::Set(d, -0.0f), v);  // +0 -> -0
  const VU bits = hn::BitCast(du, z);
  const VU one = hn::Set(du, 1u);
  const VU down = hn::IfThenElse(hn::RebindMask(du, hn::Gt(z, hn::Zero(d))), hn::Sub(bits, one), hn::Add(bits, one));
  const MF keep = hn::Eq(v, hn::Set(d, -kInf));
  return hn::IfThenElse(keep, v, hn::BitCast(d, down));
}

// offset_ray_origin (hit.h) with scale 1.
HWY_INLINE V3 OffsetRayOrigin(const V3& p, const V3& p_error, const V3& n, const V3& w) {
  const DF d;
  const VF m = MaxComponent3(p_error);
  const VF sum = hn::Add(hn::Add(hn::Abs(n.x), hn::Abs(n.y)), hn::Abs(n.z));
  const VF dist = hn::Mul(hn::Mul(m, sum), hn::Set(d, 1.0f));
  V3 offset = Mul3(n, dist);
  offset = Select3(hn::Lt(Dot3(w, n), hn::Zero(d)), Neg3(offset), offset);
  const V3 po = Add3(p, offset);
  auto round = [&](VF o, VF v) {
    return hn::IfThenElse(hn::Gt(o, hn::Zero(d)), NextFloatUp(v),
                          hn::IfThenElse(hn::Lt(o, hn::Zero(d)), NextFloatDown(v), v));
  };
  return {round(offset.x, po.x), round(offset.y, po.y), round(offset.z, po.z)};
}

// --- Frames (math.h) ---------------------------------------------------------------

struct VFrame {
  V3 s, t, n;
  V3 ToLocal(const V3& v) const { return {Dot3(v, s), Dot3(v, t), Dot3(v, n)}; }
  V3 ToWorld(const V3& v) const { return Add3(Add3(Mul3(s, v.x), Mul3(t, v.y)), Mul3(n, v.z)); }
};
// Duff et al.'s branchless basis, operation for operation as Frame(normal).
HWY_INLINE VFrame MakeFrame(const V3& n) {
  const DF d;
  const VF one = hn::Set(d, 1.0f);
  const VF sign = hn::CopySign(one, n.z);
  const VF a = hn::Div(hn::Set(d, -1.0f), hn::Add(sign, n.z));
  const VF b = hn::Mul(hn::Mul(n.x, n.y), a);
  VFrame f;
  f.n = n;
  f.s = {hn::Add(one, hn::Mul(hn::Mul(hn::Mul(sign, n.x), n.x), a)), hn::Mul(sign, b), hn::Mul(hn::Neg(sign), n.x)};
  f.t = {b, hn::Add(sign, hn::Mul(hn::Mul(n.y, n.y), a)), hn::Neg(n.y)};
  return f;
}

// --- Sampling (sampling.h) ----------------------------------------------------------

HWY_INLINE void CosSinQuarter(VF a, VF* c, VF* s) {
  const DF d;
  const VF a2 = hn::Mul(a, a);
  const VF one = hn::Set(d, 1.0f);
  *c = hn::Add(one, hn::Mul(a2, hn::Add(hn::Set(d, -1.0f / 2),
                                        hn::Mul(a2, hn::Add(hn::Set(d, 1.0f / 24),
                                                            hn::Mul(a2, hn::Add(hn::Set(d, -1.0f / 720),
                                                                                hn::Mul(a2, hn::Set(d, 1.0f / 40320)))))))));
  *s = hn::Mul(a, hn::Add(one, hn::Mul(a2, hn::Add(hn::Set(d, -1.0f / 6),
                                                   hn::Mul(a2, hn::Add(hn::Set(d, 1.0f / 120),
                                                                       hn::Mul(a2, hn::Add(hn::Set(d, -1.0f / 5040),
                                                                                           hn::Mul(a2, hn::Set(d, 1.0f / 362880))))))))));
}

// cos_sin_2pi (sampling.h).
HWY_INLINE void CosSin2Pi(VF u, VF* c, VF* s) {
  const DF d;
  const DI di;
  const VF t = hn::Mul(hn::Set(d, 4.0f), u);
  const VF q = hn::Floor(t);
  const VF f = hn::Sub(t, q);
  const MF upper = hn::Ge(f, hn::Set(d, 0.5f));
  VF cq, sq;
  CosSinQuarter(hn::Mul(hn::IfThenElse(upper, hn::Sub(f, hn::Set(d, 1.0f)), f), hn::Set(d, kPi / 2)), &cq, &sq);
  VF cc = hn::IfThenElse(upper, hn::Neg(sq), cq), ss = hn::IfThenElse(upper, cq, sq);
  const VI quadrant = hn::And(hn::ConvertTo(di, q), hn::Set(di, 3));
  const MF half = hn::RebindMask(d, hn::Eq(hn::And(quadrant, hn::Set(di, 2)), hn::Set(di, 2)));
  cc = hn::IfThenElse(half, hn::Neg(cc), cc);
  ss = hn::IfThenElse(half, hn::Neg(ss), ss);
  const MF odd = hn::RebindMask(d, hn::Eq(hn::And(quadrant, hn::Set(di, 1)), hn::Set(di, 1)));
  *c = hn::IfThenElse(odd, hn::Neg(ss), cc);
  *s = hn::IfThenElse(odd, cc, ss);
}

// sample_disk_concentric: both of its branches as one, by selecting the ratio.
HWY_INLINE void SampleDiskConcentric(VF ux, VF uy, VF* dx, VF* dy) {
  const DF d;
  const VF two = hn::Set(d, 2.0f), one = hn::Set(d, 1.0f);
  const VF ox = hn::Sub(hn::Mul(two, ux), one), oy = hn::Sub(hn::Mul(two, uy), one);
  const MF wide = hn::Gt(hn::Abs(ox), hn::Abs(oy));
  const VF ratio = hn::Div(hn::IfThenElse(wide, oy, ox), hn::IfThenElse(wide, ox, oy));
  VF c, s;
  CosSinQuarter(hn::Mul(hn::Set(d, kPi / 4), ratio), &c, &s);
  const VF r = hn::IfThenElse(wide, ox, oy);
  const MF origin = hn::And(hn::Eq(ox, hn::Zero(d)), hn::Eq(oy, hn::Zero(d)));
  *dx = hn::IfThenZeroElse(origin, hn::Mul(r, hn::IfThenElse(wide, c, s)));
  *dy = hn::IfThenZeroElse(origin, hn::Mul(r, hn::IfThenElse(wide, s, c)));
}

HWY_INLINE VF SafeSqrt(VF v) { return hn::Sqrt(StdMax(hn::Zero(DF()), v)); }

HWY_INLINE V3 SampleCosineHemisphere(VF ux, VF uy) {
  VF x, y;
  SampleDiskConcentric(ux, uy, &x, &y);
  const VF z = SafeSqrt(hn::Sub(hn::Sub(hn::Set(DF(), 1.0f), hn::Mul(x, x)), hn::Mul(y, y)));
  return {x, y, z};
}
HWY_INLINE VF CosineHemispherePdf(VF cos_theta) {
  return hn::Mul(StdMax(hn::Zero(DF()), cos_theta), hn::Set(DF(), kInvPi));
}

// power_heuristic: a^2 / (a^2 + b^2); 1 when a^2 is infinite, 0 when both vanish.
HWY_INLINE VF PowerHeuristic(VF pdf_a, VF pdf_b) {
  const DF d;
  const VF a = hn::Mul(pdf_a, pdf_a), b = hn::Mul(pdf_b, pdf_b);
  const VF sum = hn::Add(a, b);
  const VF w = hn::IfThenElse(hn::Gt(sum, hn::Zero(d)), hn::Div(a, sum), hn::Zero(d));
  return hn::IfThenElse(hn::Eq(hn::Abs(a), hn::Set(d, kInf)), hn::Set(d, 1.0f), w);
}

// --- The sampler (sampler.h) --------------------------------------------------------

HWY_INLINE VU ReverseBits(VU v) {
#if HWY_TARGET == HWY_SCALAR
  const DU d;
  v = hn::Or(hn::And(hn::ShiftRight<1>(v), hn::Set(d, 0x55555555u)), hn::ShiftLeft<1>(hn::And(v, hn::Set(d, 0x55555555u))));
  v = hn::Or(hn::And(hn::ShiftRight<2>(v), hn::Set(d, 0x33333333u)), hn::ShiftLeft<2>(hn::And(v, hn::Set(d, 0x33333333u))));
  v = hn::Or(hn::And(hn::ShiftRight<4>(v), hn::Set(d, 0x0F0F0F0Fu)), hn::ShiftLeft<4>(hn::And(v, hn::Set(d, 0x0F0F0F0Fu))));
  v = hn::Or(hn::And(hn::ShiftRight<8>(v), hn::Set(d, 0x00FF00FFu)), hn::ShiftLeft<8>(hn::And(v, hn::Set(d, 0x00FF00FFu))));
  return hn::Or(hn::ShiftRight<16>(v), hn::ShiftLeft<16>(v));
#else
  // A byte's bits reversed by two nibble lookups, then the bytes of each lane
  // reversed: seven operations instead of the five shift-and-mask rounds
  // (the sampler reverses three or four words per draw).
  const DU d;
  const hn::Repartition<uint8_t, DU> d8;
  alignas(16) static constexpr uint8_t kNibbleHigh[16] = {0x00, 0x80, 0x40, 0xC0, 0x20, 0xA0, 0x60, 0xE0,
                                                          0x10, 0x90, 0x50, 0xD0, 0x30, 0xB0, 0x70, 0xF0};
  alignas(16) static constexpr uint8_t kNibbleLow[16] = {0x0, 0x8, 0x4, 0xC, 0x2, 0xA, 0x6, 0xE,
                                                         0x1, 0x9, 0x5, 0xD, 0x3, 0xB, 0x7, 0xF};
  alignas(16) static constexpr uint8_t kBytes[16] = {3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12};
  const VU mask = hn::Set(d, 0x0F0F0F0Fu);
  const auto low = hn::BitCast(d8, hn::And(v, mask));
  const auto high = hn::BitCast(d8, hn::And(hn::ShiftRight<4>(v), mask));
  const auto bytes = hn::Or(hn::TableLookupBytes(hn::LoadDup128(d8, kNibbleHigh), low),
                            hn::TableLookupBytes(hn::LoadDup128(d8, kNibbleLow), high));
  return hn::BitCast(d, hn::TableLookupBytes(bytes, hn::LoadDup128(d8, kBytes)));
#endif
}

HWY_INLINE VU LaineKarras(VU x, VU seed) {
  const DU d;
  x = hn::Add(x, seed);
  x = hn::Xor(x, hn::Mul(x, hn::Set(d, 0x6c50b47cu)));
  x = hn::Xor(x, hn::Mul(x, hn::Set(d, 0xb82f1e52u)));
  x = hn::Xor(x, hn::Mul(x, hn::Set(d, 0xc7afe638u)));
  x = hn::Xor(x, hn::Mul(x, hn::Set(d, 0x8d22f6e6u)));
  return x;
}

// Sobol dimension 2 with its bits reversed: the index's bits as a polynomial
// in y, shifted to y + 1 over GF(2) (sobol::dim2_reversed in sampler.h).
HWY_INLINE VU Dim2Reversed(VU v) {
  const DU d;
  v = hn::Xor(v, hn::And(hn::ShiftRight<1>(v), hn::Set(d, 0x55555555u)));
  v = hn::Xor(v, hn::And(hn::ShiftRight<2>(v), hn::Set(d, 0x33333333u)));
  v = hn::Xor(v, hn::And(hn::ShiftRight<4>(v), hn::Set(d, 0x0F0F0F0Fu)));
  v = hn::Xor(v, hn::And(hn::ShiftRight<8>(v), hn::Set(d, 0x00FF00FFu)));
  return hn::Xor(v, hn::And(hn::ShiftRight<16>(v), hn::Set(d, 0x0000FFFFu)));
}

HWY_INLINE VF ToUnitFloat(VU bits) {
  const DF d;
  return hn::Mul(hn::ConvertTo(d, hn::BitCast(DI(), hn::ShiftRight<8>(bits))), hn::Set(d, 0x1p-24f));
}

// 64-bit products modulo 2^64 by a constant, from 32-bit multiplies where the
// target has no 64-bit one.
HWY_INLINE V64 Mul64(V64 a, uint64_t constant) {
  const D64 d;
#if HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL || HWY_TARGET == HWY_EMU128 || HWY_TARGET == HWY_SCALAR
  return hn::Mul(a, hn::Set(d, constant));
#else
  const DU du;
  const V64 b = hn::Set(d, constant);
  const V64 lo = hn::MulEven(hn::BitCast(du, a), hn::BitCast(du, b));
  const V64 cross1 = hn::BitCast(d, hn::Mul(hn::BitCast(du, hn::ShiftRight<32>(a)), hn::BitCast(du, b)));
  const V64 cross2 = hn::BitCast(d, hn::Mul(hn::BitCast(du, a), hn::BitCast(du, hn::ShiftRight<32>(b))));
  return hn::Add(lo, hn::ShiftLeft<32>(hn::Add(cross1, cross2)));
#endif
}

HWY_INLINE V64 Mix64(V64 v) {
  v = hn::Xor(v, hn::ShiftRight<30>(v));
  v = Mul64(v, 0xbf58476d1ce4e5b9ull);
  v = hn::Xor(v, hn::ShiftRight<27>(v));
  v = Mul64(v, 0x94d049bb133111ebull);
  return hn::Xor(v, hn::ShiftRight<31>(v));
}

#if HWY_TARGET == HWY_SCALAR
// Highway's scalar target (the fallback when GCC's EMU128 is unusable) has
// one lane: the lane's sampler is the scalar Sampler itself.
struct Wide {
  uint64_t v;
};
HWY_INLINE Wide GatherWide(const uint64_t* base, VI idx) { return {base[hn::GetLane(idx)]}; }

class LaneSampler {
 public:
  LaneSampler(const Wide& key, const Wide& index, VU dim)
      : s_(Sampler::resume(key.v, index.v, hn::GetLane(dim))) {}
  VU dim() const { return hn::Set(DU(), s_.dimension()); }
  void Skip(uint32_t dims) { s_.set_dimension(s_.dimension() + dims); }
  VF Next1D() { return hn::Set(DF(), s_.next_1d()); }
  void Next2D(VF* x, VF* y) {
    const Vec2f u = s_.next_2d();
    *x = hn::Set(DF(), u.x);
    *y = hn::Set(DF(), u.y);
  }

 private:
  Sampler s_;
};
#else
// A vector of u32 lanes held as two vectors of u64.
struct Wide {
  V64 lo, hi;  // lanes [0, N/2) and [N/2, N)
};
HWY_INLINE Wide LoadWide(const uint64_t* p) {
  const D64 d;
  return {hn::Load(d, p), hn::Load(d, p + hn::Lanes(d))};
}
HWY_INLINE Wide PromoteWide(VU v) {
  const D64 d;
  const hn::Half<DU> dh;
  return {hn::PromoteTo(d, hn::LowerHalf(dh, v)), hn::PromoteTo(d, hn::UpperHalf(dh, v))};
}
HWY_INLINE Wide GatherWide(const uint64_t* base, VI idx) {
  const D64 d;
  const hn::RebindToSigned<D64> di;
  const hn::Half<DI> dh;
  return {hn::GatherIndex(d, base, hn::PromoteTo(di, hn::LowerHalf(dh, idx))),
          hn::GatherIndex(d, base, hn::PromoteTo(di, hn::UpperHalf(dh, idx)))};
}
// The low and the high 32 bits of each lane.
HWY_INLINE VU Low32(const Wide& w) {
  const DU d;
  return hn::ConcatEven(d, hn::BitCast(d, w.hi), hn::BitCast(d, w.lo));
}
HWY_INLINE VU High32(const Wide& w) {
  const DU d;
  return hn::ConcatOdd(d, hn::BitCast(d, w.hi), hn::BitCast(d, w.lo));
}

// The sampler of a vector of lanes, each Sampler::resume(key, index, dim).
class LaneSampler {
 public:
  HWY_INLINE LaneSampler(const Wide& key, const Wide& index, VU dim) : key_(key), index_(index), dim_(dim) {
    index_lo_ = Low32(index_);
    const VU index_hi = High32(index_);
    // Indices beyond 2^32 fold their high bits into the shuffle; mix64(0) = 0.
    high_ = hn::AllTrue(DU(), hn::Eq(index_hi, hn::Zero(DU())))
                ? hn::Zero(DU())
                : Low32(Wide{Mix64(hn::ShiftRight<32>(index_.lo)), Mix64(hn::ShiftRight<32>(index_.hi))});
  }
  VU dim() const { return dim_; }
  // Draws whose value the caller does not use (the light choice with one
  // light, a single lobe's choice): only the dimension moves on, as it does
  // in the scalar code that draws them.
  void Skip(uint32_t dims) { dim_ = hn::Add(dim_, hn::Set(DU(), dims)); }

  HWY_INLINE VF Next1D() {
    const DU d;
    const MF sobol = hn::RebindMask(DF(), hn::Lt(dim_, hn::Set(d, kSobolDimensions)));
    VF value = hn::Zero(DF());
    if (!hn::AllFalse(DF(), sobol)) {
      const Wide a = Seeds(dim_);
      const VU i = ShuffledIndex(hn::Xor(Low32(a), high_));
      value = ToUnitFloat(ReverseBits(LaineKarras(i, High32(a))));
    }
    if (!hn::AllTrue(DF(), sobol)) value = hn::IfThenElse(sobol, value, ToUnitFloat(Low32(Hashed(dim_))));
    dim_ = hn::Add(dim_, hn::Set(d, 1u));
    return value;
  }
  HWY_INLINE void Next2D(VF* x, VF* y) {
    const DU d;
    const MF sobol = hn::RebindMask(DF(), hn::Lt(dim_, hn::Set(d, kSobolDimensions)));
    *x = *y = hn::Zero(DF());
    if (!hn::AllFalse(DF(), sobol)) {
      const Wide a = Seeds(dim_);
      const VU i = ShuffledIndex(hn::Xor(Low32(a), high_));
      const VU seed_y = Low32(Wide{Mix64(a.lo), Mix64(a.hi)});
      *x = ToUnitFloat(ReverseBits(LaineKarras(i, High32(a))));
      *y = ToUnitFloat(ReverseBits(LaineKarras(Dim2Reversed(i), seed_y)));
    }
    if (!hn::AllTrue(DF(), sobol)) {
      const Wide h = Hashed(dim_);
      *x = hn::IfThenElse(sobol, *x, ToUnitFloat(Low32(h)));
      *y = hn::IfThenElse(sobol, *y, ToUnitFloat(High32(h)));
    }
    dim_ = hn::Add(dim_, hn::Set(d, 2u));
  }

 private:
  HWY_INLINE static V64 DimTerm(V64 dim) { return Mul64(dim, 0x9e3779b97f4a7c15ull); }
  // mix64(key ^ dim * golden): the shuffle seed (low half) and x scramble (high).
  HWY_INLINE Wide Seeds(VU dim) const {
    const Wide d = PromoteWide(dim);
    return {Mix64(hn::Xor(key_.lo, DimTerm(d.lo))), Mix64(hn::Xor(key_.hi, DimTerm(d.hi)))};
  }
  HWY_INLINE VU ShuffledIndex(VU seed) const { return ReverseBits(LaineKarras(ReverseBits(index_lo_), seed)); }
  HWY_INLINE Wide Hashed(VU dim) const {
    const Wide d = PromoteWide(dim);
    return {Mix64(hn::Xor(hn::Xor(key_.lo, Mix64(index_.lo)), DimTerm(d.lo))),
            Mix64(hn::Xor(hn::Xor(key_.hi, Mix64(index_.hi)), DimTerm(d.hi)))};
  }

  Wide key_, index_;
  VU dim_;
  VU index_lo_, high_;
};
#endif  // HWY_TARGET == HWY_SCALAR

}  // namespace snell::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#endif  // SNELL_CORE_SIMD_INL_H_
