// Highway compiles this file once per target (foreach_target.h); the
// HWY_ONCE part at the end dispatches to the best one at run time.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "integrators/path_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include "core/simd-inl.h"
#include "integrators/path_batch.h"
#include "integrators/path_kernels.h"

HWY_BEFORE_NAMESPACE();
namespace snell::HWY_NAMESPACE {

// --- Lane access ------------------------------------------------------------------

inline V3 Gather3(const Vec3Lanes& v, VI idx) { return Gather3(v.x.data(), v.y.data(), v.z.data(), idx); }
inline void Scatter3(const V3& value, Vec3Lanes& v, VI idx) { Scatter3(value, v.x.data(), v.y.data(), v.z.data(), idx); }
inline V3 Gather3(const RgbLanes& v, VI idx) { return Gather3(v.r.data(), v.g.data(), v.b.data(), idx); }
inline void Scatter3(const V3& value, RgbLanes& v, VI idx) { Scatter3(value, v.r.data(), v.g.data(), v.b.data(), idx); }
inline V3 Gather3(const std::vector<float>* v, VI idx) { return Gather3(v[0].data(), v[1].data(), v[2].data(), idx); }
inline V3 Load3(const Vec3Lanes& v, size_t i) { return Load3(v.x.data(), v.y.data(), v.z.data(), i); }
inline void Store3(const V3& value, Vec3Lanes& v, size_t i) { Store3(value, v.x.data(), v.y.data(), v.z.data(), i); }

inline VU GatherU(const uint32_t* p, VI idx) { return hn::BitCast(DU(), hn::GatherIndex(DI(), reinterpret_cast<const int32_t*>(p), idx)); }
inline VI GatherI(const int32_t* p, VI idx) { return hn::GatherIndex(DI(), p, idx); }
inline VF GatherF(const float* p, VI idx) { return hn::GatherIndex(DF(), p, idx); }
inline void ScatterU(VU v, uint32_t* p, VI idx) { hn::ScatterIndex(hn::BitCast(DI(), v), DI(), reinterpret_cast<int32_t*>(p), idx); }
// Bytes per shape, widened.
inline VU GatherBytes(const uint8_t* p, VI idx) {
  alignas(64) int32_t i[HWY_MAX_BYTES / 4];
  alignas(64) uint32_t out[HWY_MAX_BYTES / 4];
  hn::Store(idx, DI(), i);
  for (size_t k = 0; k < hn::Lanes(DI()); ++k) out[k] = p[i[k]];
  return hn::Load(DU(), out);
}

inline LaneSampler GatherSampler(const PathLanes& l, VI idx) {
  return LaneSampler(GatherWide(l.key.data(), idx), GatherWide(l.index.data(), idx), GatherU(l.dim.data(), idx));
}

inline MF AsMask(hn::Mask<DU> m) { return hn::RebindMask(DF(), m); }
inline MF AsMaskI(hn::Mask<DI> m) { return hn::RebindMask(DF(), m); }

// --- Camera rays ------------------------------------------------------------------

void CameraRays(const Camera& camera, PathLanes& l, uint32_t first, uint32_t n) {
  const DF d;
  const DI di;
  const size_t N = hn::Lanes(d);
  const V3 forward = Splat3(camera.forward()), right = Splat3(camera.right()), up = Splat3(camera.up());
  const V3 origin = Splat3(camera.position());
  const VF width = hn::Set(d, float(camera.width())), height = hn::Set(d, float(camera.height()));
  const VF one = hn::Set(d, 1.0f), two = hn::Set(d, 2.0f);
  for (uint32_t e = 0; e < n; e += uint32_t(N)) {
    const VI idx = hn::Add(hn::Iota(di, int32_t(first + e)), hn::Zero(di));
    LaneSampler sampler = GatherSampler(l, idx);
    VF jx, jy;
    sampler.Next2D(&jx, &jy);
    const VF x = hn::Add(hn::ConvertTo(d, GatherI(l.px.data(), idx)), jx);
    const VF y = hn::Add(hn::ConvertTo(d, GatherI(l.py.data(), idx)), jy);
    // Camera::generate.
    const VF sx = hn::Sub(hn::Div(hn::Mul(two, x), width), one);
    const VF sy = hn::Sub(one, hn::Div(hn::Mul(two, y), height));
    const V3 dir = Normalize3(Add3(Add3(forward, Mul3(right, sx)), Mul3(up, sy)));
    Scatter3(origin, l.o, idx);
    Scatter3(dir, l.d, idx);
    ScatterU(sampler.dim(), l.dim.data(), idx);
  }
}

// --- Hits -------------------------------------------------------------------------

struct HitRecord {
  V3 p, p_error, ng, ns;
  VF t;
  VU shape;
};

// hit_along and make_hit for triangles (Scene::hit_along, Scene::make_hit).
void TriangleHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, MF m, HitRecord& h) {
  const DF d;
  const DI di;
  const VI tri = hn::BitCast(di, hn::IfThenElseZero(hn::RebindMask(DU(), m), prim));
  const VI i3 = hn::Mul(tri, hn::Set(di, 3));
  const VU v0 = GatherU(s.tri_indices, i3), v1 = GatherU(s.tri_indices, hn::Add(i3, hn::Set(di, 1))),
           v2 = GatherU(s.tri_indices, hn::Add(i3, hn::Set(di, 2)));
  const V3 p0 = GatherPacked3(s.tri_vertices, hn::BitCast(di, v0));
  const V3 p1 = GatherPacked3(s.tri_vertices, hn::BitCast(di, v1));
  const V3 p2 = GatherPacked3(s.tri_vertices, hn::BitCast(di, v2));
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
    const VI base = hn::IfThenElseZero(hn::RebindMask(di, smooth), hn::Sub(nb, fv));
    auto normal = [&](VU vi) { return GatherPacked3(s.normals, hn::IfThenElseZero(hn::RebindMask(di, smooth), hn::Add(base, hn::BitCast(di, vi)))); };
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
  h.shape = hn::IfThenElse(hn::RebindMask(DU(), m), shape, h.shape);
}

void QuadHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, MF m, HitRecord& h) {
  const DF d;
  const VI q = hn::BitCast(DI(), hn::IfThenElseZero(hn::RebindMask(DU(), m), prim));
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
  h.shape = hn::IfThenElse(hn::RebindMask(DU(), m), GatherU(s.quad_shape.data(), q), h.shape);
}

void SphereHits(const KernelScene& s, VU prim, const V3& o, const V3& dir, VF t_embree, MF m, HitRecord& h) {
  const DF d;
  const VI i = hn::BitCast(DI(), hn::IfThenElseZero(hn::RebindMask(DU(), m), prim));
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
  h.shape = hn::IfThenElse(hn::RebindMask(DU(), m), GatherU(s.sphere_shape.data(), i), h.shape);
}

void ResolveHits(const KernelScene& s, PathLanes& l, uint32_t n) {
  const DF d;
  const DU du;
  const size_t N = hn::Lanes(d);
  for (uint32_t i = 0; i < n; i += uint32_t(N)) {
    const VU prim = hn::Load(du, l.prim.data() + i);
    const VU type = hn::Load(du, l.type.data() + i);
    // Lanes past n are free: whatever they hold is not a hit.
    const MF hit = hn::And(hn::FirstN(d, n - i), AsMask(hn::Ne(prim, hn::Set(du, kNoHit))));
    if (hn::AllFalse(d, hit)) continue;
    const V3 o = Load3(l.o, i), dir = Load3(l.d, i);
    HitRecord h{o, o, o, o, hn::Zero(d), hn::Zero(du)};
    auto of_type = [&](GeometryType g) { return hn::And(hit, AsMask(hn::Eq(type, hn::Set(du, uint32_t(g))))); };
    const MF tri = of_type(GeometryType::Triangles), quad = of_type(GeometryType::Quads),
             sphere = of_type(GeometryType::Spheres);
    if (!hn::AllFalse(d, tri)) TriangleHits(s, prim, o, dir, tri, h);
    if (!hn::AllFalse(d, quad)) QuadHits(s, prim, o, dir, quad, h);
    if (!hn::AllFalse(d, sphere)) SphereHits(s, prim, o, dir, hn::Load(d, l.t_hit.data() + i), sphere, h);
    Store3(h.p, l.p, i);
    Store3(h.p_error, l.p_error, i);
    Store3(h.ng, l.ng, i);
    Store3(h.ns, l.ns, i);
    hn::Store(h.t, d, l.t_hit.data() + i);
    hn::Store(h.shape, du, l.shape.data() + i);
  }
}

// --- Emission after a BSDF sample, and Russian roulette --------------------------------

void BounceHits(const KernelScene& s, const PathSettings& settings, PathLanes& l, const uint32_t* list, uint32_t n,
                uint32_t* ended) {
  const DF d;
  const DU du;
  const DI di;
  const size_t N = hn::Lanes(d);
  for (uint32_t e = 0; e < n; e += uint32_t(N)) {
    const VI idx = hn::BitCast(di, hn::LoadU(du, list + e));
    const VI shape = hn::BitCast(di, GatherU(l.shape.data(), idx));
    const V3 wo = Neg3(Gather3(l.d, idx));
    const V3 p = Gather3(l.p, idx), ng = Gather3(l.ng, idx);
    V3 beta = Gather3(l.beta, idx), rr = Gather3(l.rr, idx);
    V3 acc = Gather3(l.acc, idx);
    // Emission met by a BSDF sample, weighted by MIS against light sampling (Scene::emitted, LightSet::pdf_area).
    const V3 le = Gather3(s.emission, shape);
    const MF emits = hn::Not(hn::And(hn::Eq(le.x, hn::Zero(d)), hn::And(hn::Eq(le.y, hn::Zero(d)), hn::Eq(le.z, hn::Zero(d)))));
    if (!hn::AllFalse(d, emits)) {
      const MF facing = hn::Or(AsMask(hn::Ne(GatherBytes(s.two_sided.data(), shape), hn::Zero(du))),
                               hn::Gt(Dot3(wo, ng), hn::Zero(d)));
      const VF selection = GatherF(s.light_selection.data(), shape);
      const V3 to = Sub3(p, Gather3(l.prev_p, idx));
      const VF dist2 = Dot3(to, to);
      const VF cos_light = hn::Div(hn::Abs(Dot3(ng, to)), hn::Sqrt(dist2));
      const VF pdf_area = hn::Div(hn::Mul(selection, dist2), hn::Mul(cos_light, GatherF(s.light_area.data(), shape)));
      const MF is_light = hn::And(hn::Gt(selection, hn::Zero(d)), hn::Gt(cos_light, hn::Zero(d)));
      const VF light_pdf = hn::IfThenElseZero(is_light, pdf_area);
      const MF delta = AsMask(hn::Ne(GatherU(l.delta.data(), idx), hn::Zero(du)));
      const VF w = hn::IfThenElse(delta, hn::Set(d, 1.0f), PowerHeuristic(GatherF(l.bsdf_pdf.data(), idx), light_pdf));
      const V3 add = Mul3(Mul3(beta, le), w);
      acc = Select3(hn::And(emits, facing), Add3(acc, add), acc);
      Scatter3(acc, l.acc, idx);
    }
    // Russian roulette on the eta-free throughput; u is drawn every bounce.
    LaneSampler sampler = GatherSampler(l, idx);
    const VF u_rr = sampler.Next1D();
    ScatterU(sampler.dim(), l.dim.data(), idx);
    const VI depth = hn::BitCast(di, GatherU(l.depth.data(), idx));
    const MF roulette = AsMaskI(hn::Not(hn::Lt(depth, hn::Set(di, int32_t(settings.rr_depth)))));
    const VF survive = StdMin(hn::Set(d, kMaxSurvival), StdMax(rr.x, StdMax(rr.y, rr.z)));
    const MF killed = hn::And(roulette, hn::Or(hn::Not(hn::Gt(survive, hn::Zero(d))), hn::Ge(u_rr, survive)));
    const MF scaled = hn::AndNot(killed, roulette);
    if (!hn::AllFalse(d, scaled)) {
      const VF inv = hn::Div(hn::Set(d, 1.0f), survive);
      beta = Select3(scaled, Mul3(beta, inv), beta);
      rr = Select3(scaled, Mul3(rr, inv), rr);
      Scatter3(beta, l.beta, idx);
      Scatter3(rr, l.rr, idx);
    }
    hn::StoreU(hn::IfThenElseZero(hn::RebindMask(du, killed), hn::Set(du, 1u)), du, ended + e);
  }
}

// --- Shading -----------------------------------------------------------------------

// The shading frame at a hit, with wo in it (shading_point in common.h).
struct VShading {
  VFrame frame;
  V3 wo;  // local
};
inline VShading ShadingPoint(const V3& wo_world, const V3& ng, const V3& ns) {
  const DF d;
  const MF front = hn::Gt(Dot3(wo_world, ng), hn::Zero(d));
  const MF agree = hn::Not(hn::Xor(hn::Gt(Dot3(wo_world, ns), hn::Zero(d)), front));
  VShading sp;
  sp.frame = MakeFrame(Select3(agree, ns, ng));
  sp.wo = sp.frame.ToLocal(wo_world);
  return sp;
}

// The next ray: throughput, the vertex for MIS, the origin (spawn_ray).
inline void ContinuePath(PathLanes& l, VI idx, const V3& p, const V3& p_error, const V3& ng, const VShading& sp,
                         const V3& wi, const V3& weight_eta, const V3& weight, VF pdf, bool delta) {
  const DF d;
  Scatter3(Mul3(Gather3(l.beta, idx), weight_eta), l.beta, idx);
  Scatter3(Mul3(Gather3(l.rr, idx), weight), l.rr, idx);
  ScatterU(hn::Add(GatherU(l.depth.data(), idx), hn::Set(DU(), 1u)), l.depth.data(), idx);
  Scatter3(p, l.prev_p, idx);
  Scatter3(Select3(hn::Gt(sp.wo.z, hn::Zero(d)), sp.frame.n, Neg3(sp.frame.n)), l.side, idx);
  hn::ScatterIndex(pdf, d, l.bsdf_pdf.data(), idx);
  ScatterU(hn::Set(DU(), delta ? 1u : 0u), l.delta.data(), idx);
  Scatter3(OffsetRayOrigin(p, p_error, ng, wi), l.o, idx);
  Scatter3(wi, l.d, idx);
}

inline MF IsBlack(const V3& c) {
  const DF d;
  return hn::And(hn::Eq(c.x, hn::Zero(d)), hn::And(hn::Eq(c.y, hn::Zero(d)), hn::Eq(c.z, hn::Zero(d))));
}

void ShadeDiffuse(const KernelScene& s, const PathSettings& settings, PathLanes& l, const uint32_t* list, uint32_t n,
                  ShadowSink& shadows, uint32_t* ended) {
  const DF d;
  const DU du;
  const DI di;
  const size_t N = hn::Lanes(d);
  const KernelScene::QuadLight& light = s.light;
  const V3 lc = Splat3(light.corner), lu = Splat3(light.edge_u), lv = Splat3(light.edge_v);
  const V3 ln = Splat3(light.normal), lerr = Splat3(light.error);
  const V3 radiance = Splat3({light.radiance.r, light.radiance.g, light.radiance.b});
  const VF area = hn::Set(d, light.area);
  const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f), inv_pi = hn::Set(d, kInvPi);
  for (uint32_t e = 0; e < n; e += uint32_t(N)) {
    const MF live = hn::FirstN(d, n - e);
    const VI idx = hn::BitCast(di, hn::LoadU(du, list + e));
    const V3 p = Gather3(l.p, idx), p_error = Gather3(l.p_error, idx), ng = Gather3(l.ng, idx);
    const V3 wo_world = Neg3(Gather3(l.d, idx));
    const VShading sp = ShadingPoint(wo_world, ng, Gather3(l.ns, idx));
    const VI shape = hn::BitCast(di, GatherU(l.shape.data(), idx));
    const V3 albedo = Gather3(s.albedo, shape);
    const VI depth = hn::BitCast(di, GatherU(l.depth.data(), idx));
    const MF room = AsMaskI(hn::Lt(depth, hn::Set(di, int32_t(settings.max_depth))));
    LaneSampler sampler = GatherSampler(l, idx);

    // Light the vertex directly (prepare_direct with the quad light of sample_area).
    if (!hn::AllFalse(d, hn::And(live, room))) {
      const VF u_select = sampler.Next1D();
      (void)u_select;  // one light: nothing to choose
      VF ux, uy;
      sampler.Next2D(&ux, &uy);
      const V3 wo2 = sp.frame.ToWorld(sp.wo);
      const V3 y = Add3(Add3(lc, Mul3(lu, ux)), Mul3(lv, uy));
      const V3 to = Sub3(y, p);
      const VF dist2 = Dot3(to, to);
      const VF dist = hn::Sqrt(dist2);
      const V3 wi = Div3(to, dist);
      const VF cos_light = Dot3(Neg3(wi), ln);
      MF ok = hn::And(hn::And(live, room), hn::Gt(dist2, zero));
      if (!light.two_sided) ok = hn::And(ok, hn::Gt(cos_light, zero));
      ok = hn::And(ok, hn::Ne(cos_light, zero));
      const VF pdf = hn::Div(dist2, hn::Mul(hn::Abs(cos_light), area));
      ok = hn::And(ok, hn::Gt(pdf, zero));
      // geometric_side_ok(hit, wo, wi, reflection)
      ok = hn::And(ok, hn::Gt(hn::Mul(Dot3(wo2, ng), Dot3(wi, ng)), zero));
      const V3 wi_local = sp.frame.ToLocal(wi);
      const MF same = hn::Gt(hn::Mul(sp.wo.z, wi_local.z), zero);
      const VF cos_i = hn::Abs(wi_local.z);
      const V3 f = Select3(same, Mul3(Mul3(albedo, inv_pi), cos_i), {zero, zero, zero});
      ok = hn::And(ok, hn::Not(IsBlack(f)));
      if (!hn::AllFalse(d, ok)) {
        const V3 target = OffsetRayOrigin(y, lerr, ln, Neg3(wi));
        const V3 origin = OffsetRayOrigin(p, p_error, ng, Sub3(target, p));
        const V3 dir = Sub3(target, origin);
        const VF bsdf_pdf = hn::IfThenElseZero(same, CosineHemispherePdf(cos_i));
        const VF weight = PowerHeuristic(pdf, bsdf_pdf);
        const V3 value = Mul3(Mul3(f, radiance), hn::Div(weight, pdf));
        const V3 beta = Gather3(l.beta, idx);
        const V3 nee = Mul3(beta, value);
        // Only lanes with a shadow ray write: the list's padding repeats a scratch lane.
        alignas(64) int32_t lanes[HWY_MAX_BYTES / 4];
        alignas(64) float vals[3][HWY_MAX_BYTES / 4];
        hn::Store(idx, di, lanes);
        hn::Store(nee.x, d, vals[0]);
        hn::Store(nee.y, d, vals[1]);
        hn::Store(nee.z, d, vals[2]);
        alignas(64) uint32_t okb[HWY_MAX_BYTES / 4];
        hn::Store(hn::IfThenElseZero(hn::RebindMask(du, ok), hn::Set(du, 1u)), du, okb);
        for (size_t k = 0; k < N; ++k)
          if (okb[k]) {
            l.nee.r[lanes[k]] = vals[0][k];
            l.nee.g[lanes[k]] = vals[1][k];
            l.nee.b[lanes[k]] = vals[2][k];
          }
        const size_t c = shadows.count;
        hn::CompressStore(hn::BitCast(du, idx), hn::RebindMask(du, ok), du, shadows.owner + c);
        hn::CompressStore(origin.x, ok, d, shadows.ox + c);
        hn::CompressStore(origin.y, ok, d, shadows.oy + c);
        hn::CompressStore(origin.z, ok, d, shadows.oz + c);
        hn::CompressStore(dir.x, ok, d, shadows.dx + c);
        hn::CompressStore(dir.y, ok, d, shadows.dy + c);
        hn::CompressStore(dir.z, ok, d, shadows.dz + c);
        shadows.count += hn::CompressStore(one, ok, d, shadows.t_far + c);
      }
    }

    // Sample the next direction from the BSDF (Diffuse::sample through sample_direction).
    (void)sampler.Next1D();  // u_lobe: one lobe
    VF ux, uy;
    sampler.Next2D(&ux, &uy);
    ScatterU(sampler.dim(), l.dim.data(), idx);
    V3 wi = SampleCosineHemisphere(ux, uy);
    wi.z = hn::IfThenElse(hn::Lt(sp.wo.z, zero), hn::Neg(wi.z), wi.z);
    const VF pdf = CosineHemispherePdf(hn::Abs(wi.z));
    const V3 wi_world = sp.frame.ToWorld(wi);
    MF next = hn::And(room, hn::And(hn::Ne(sp.wo.z, zero), hn::Not(hn::Le(pdf, zero))));
    next = hn::And(next, hn::Gt(hn::Mul(Dot3(wo_world, ng), Dot3(wi_world, ng)), zero));
    next = hn::And(next, live);
    hn::StoreU(hn::IfThenZeroElse(hn::RebindMask(du, next), hn::Set(du, 1u)), du, ended + e);
    if (hn::AllFalse(d, next)) continue;
    // Lanes that end keep their state; the others move on (only they are scattered).
    const VI scratch = hn::Set(di, int32_t(l.prim.size() - 1));
    const VI target_idx = hn::IfThenElse(hn::RebindMask(di, next), idx, scratch);
    const V3 eta_weight = albedo;  // reflection: eta_ratio 1, so weight * 1
    ContinuePath(l, target_idx, p, p_error, ng, sp, wi_world, Mul3(eta_weight, one), albedo, pdf, false);
  }
}

// Fresnel reflectance of a smooth dielectric (fresnel_dielectric in core/fresnel.h).
inline VF FresnelDielectric(VF cos_i, VF eta_i, VF eta_t) {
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

void ShadeSpecular(const KernelScene& s, const PathSettings& settings, PathLanes& l, const uint32_t* list, uint32_t n,
                   uint32_t* ended) {
  const DF d;
  const DU du;
  const DI di;
  const size_t N = hn::Lanes(d);
  const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
  for (uint32_t e = 0; e < n; e += uint32_t(N)) {
    const MF live = hn::FirstN(d, n - e);
    const VI idx = hn::BitCast(di, hn::LoadU(du, list + e));
    const V3 p = Gather3(l.p, idx), p_error = Gather3(l.p_error, idx), ng = Gather3(l.ng, idx);
    const V3 wo_world = Neg3(Gather3(l.d, idx));
    const VShading sp = ShadingPoint(wo_world, ng, Gather3(l.ns, idx));
    const VI shape = hn::BitCast(di, GatherU(l.shape.data(), idx));
    const VI depth = hn::BitCast(di, GatherU(l.depth.data(), idx));
    const MF room = AsMaskI(hn::Lt(depth, hn::Set(di, int32_t(settings.max_depth))));
    LaneSampler sampler = GatherSampler(l, idx);
    const VF u_lobe = sampler.Next1D();
    VF ux, uy;
    sampler.Next2D(&ux, &uy);
    ScatterU(sampler.dim(), l.dim.data(), idx);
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
      const V3 dw{w, w, w};
      weight = Select3(dielectric, dw, weight);
      wi = Select3(hn::And(dielectric, pick_refract), refracted, wi);
      pdf = hn::IfThenElse(dielectric, share, pdf);
      eta_ratio = hn::IfThenElse(hn::And(dielectric, pick_refract), hn::Div(eta_o, eta_other), eta_ratio);
      transmit = hn::And(dielectric, pick_refract);
    }
    const V3 wi_world = sp.frame.ToWorld(wi);
    const VF a = Dot3(wo_world, ng), b = Dot3(wi_world, ng);
    // geometric_side_ok: refraction crosses the geometric surface, reflection does not.
    const VF ab = hn::Mul(a, b);
    const MF side_ok = hn::Or(hn::And(transmit, hn::Lt(ab, zero)), hn::And(hn::Not(transmit), hn::Gt(ab, zero)));
    MF next = hn::And(hn::And(room, live), hn::And(hn::Ne(wo.z, zero), side_ok));
    hn::StoreU(hn::IfThenZeroElse(hn::RebindMask(du, next), hn::Set(du, 1u)), du, ended + e);
    if (hn::AllFalse(d, next)) continue;
    const VF eta_factor = settings.eta_scaling ? hn::Mul(eta_ratio, eta_ratio) : one;
    const VI scratch = hn::Set(di, int32_t(l.prim.size() - 1));
    const VI target_idx = hn::IfThenElse(hn::RebindMask(di, next), idx, scratch);
    ContinuePath(l, target_idx, p, p_error, ng, sp, wi_world, Mul3(weight, eta_factor), weight, pdf, true);
  }
}

int64_t Target() { return HWY_TARGET; }

}  // namespace snell::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace snell {

HWY_EXPORT(CameraRays);
HWY_EXPORT(ResolveHits);
HWY_EXPORT(BounceHits);
HWY_EXPORT(ShadeDiffuse);
HWY_EXPORT(ShadeSpecular);
HWY_EXPORT(Target);

void pad_list(uint32_t* list, uint32_t n, uint32_t scratch) {
  for (uint32_t i = n; i < n + uint32_t(kLanePadding); ++i) list[i] = scratch;
}

void kernel_camera_rays(const Camera& camera, PathLanes& lanes, uint32_t first, uint32_t n) {
  HWY_DYNAMIC_DISPATCH(CameraRays)(camera, lanes, first, n);
}
void kernel_resolve_hits(const KernelScene& scene, PathLanes& lanes, uint32_t n) {
  HWY_DYNAMIC_DISPATCH(ResolveHits)(scene, lanes, n);
}
void kernel_bounce_hits(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                        const uint32_t* list, uint32_t n, uint32_t* ended) {
  HWY_DYNAMIC_DISPATCH(BounceHits)(scene, settings, lanes, list, n, ended);
}
void kernel_shade_diffuse(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                          const uint32_t* list, uint32_t n, ShadowSink& shadows, uint32_t* ended) {
  HWY_DYNAMIC_DISPATCH(ShadeDiffuse)(scene, settings, lanes, list, n, shadows, ended);
}
void kernel_shade_specular(const KernelScene& scene, const PathSettings& settings, PathLanes& lanes,
                           const uint32_t* list, uint32_t n, uint32_t* ended) {
  HWY_DYNAMIC_DISPATCH(ShadeSpecular)(scene, settings, lanes, list, n, ended);
}

const char* kernel_target() { return hwy::TargetName(HWY_DYNAMIC_DISPATCH(Target)()); }

}  // namespace snell
#endif  // HWY_ONCE
