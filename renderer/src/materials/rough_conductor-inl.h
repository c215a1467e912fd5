// Vector lanes of RoughConductor (rough_conductor.h): GGX with height-
// correlated Smith masking, sampled through the visible normals, for the path
// tracer's kernels; included once per Highway target, operation for operation
// the scalar code.
#if defined(SNELL_MATERIALS_ROUGH_CONDUCTOR_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef SNELL_MATERIALS_ROUGH_CONDUCTOR_INL_H_
#undef SNELL_MATERIALS_ROUGH_CONDUCTOR_INL_H_
#else
#define SNELL_MATERIALS_ROUGH_CONDUCTOR_INL_H_
#endif

#include "core/simd-inl.h"

HWY_BEFORE_NAMESPACE();
namespace snell::HWY_NAMESPACE {

// fresnel_schlick (core/fresnel.h).
HWY_INLINE V3 FresnelSchlick(const V3& f0, VF cos_i) {
  const DF d;
  const VF one = hn::Set(d, 1.0f);
  const VF m = StdMin(one, StdMax(hn::Zero(d), hn::Sub(one, cos_i)));
  const VF m5 = hn::Mul(hn::Mul(hn::Mul(m, m), hn::Mul(m, m)), m);
  return Add3(f0, Mul3(Sub3(Splat3({1, 1, 1}), f0), m5));
}

struct GgxLanes {
  V3 reflectance;
  VF alpha;

  HWY_INLINE VF Distribution(const V3& m) const {
    const DF d;
    const VF a2 = hn::Mul(alpha, alpha);
    const VF dd = hn::Add(hn::Mul(a2, hn::Mul(m.z, m.z)), hn::Add(hn::Mul(m.x, m.x), hn::Mul(m.y, m.y)));
    const VF v = hn::Div(a2, hn::Mul(hn::Mul(hn::Set(d, kPi), dd), dd));
    return hn::IfThenZeroElse(hn::Le(m.z, hn::Zero(d)), v);
  }
  HWY_INLINE VF Lambda(const V3& w) const {
    const DF d;
    const VF one = hn::Set(d, 1.0f);
    const VF c2 = hn::Mul(w.z, w.z);
    const VF tan2 = hn::Div(StdMax(hn::Zero(d), hn::Sub(one, c2)), c2);
    const VF v = hn::Mul(hn::Set(d, 0.5f), hn::Sub(hn::Sqrt(hn::Add(one, hn::Mul(hn::Mul(alpha, alpha), tan2))), one));
    return hn::IfThenElse(hn::Le(c2, hn::Zero(d)), hn::Set(d, kInf), v);
  }
  // The lobe is two-sided: wo and wi with wo in the upper hemisphere (to_upper).
  static HWY_INLINE V3 Flip(const V3& w, MF flip) { return {w.x, w.y, hn::IfThenElse(flip, hn::Neg(w.z), w.z)}; }

  // eval(wo, wi) * |cos theta_i| and pdf(wo, wi), local frame.
  HWY_INLINE void Eval(const V3& wo_in, const V3& wi_in, V3* f_cos, VF* pdf) const {
    const DF d;
    const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
    const MF same = hn::Gt(hn::Mul(wo_in.z, wi_in.z), zero);
    const MF flip = hn::Lt(wo_in.z, zero);
    const V3 wo = Flip(wo_in, flip), wi = Flip(wi_in, flip);
    V3 m = Add3(wo, wi);
    const MF ok = hn::And(same, hn::Ne(Dot3(m, m), zero));
    m = Normalize3(m);
    const VF lambda_o = Lambda(wo);
    const VF D = Distribution(m);
    const VF g2 = hn::Div(one, hn::Add(hn::Add(one, lambda_o), Lambda(wi)));
    const V3 f = FresnelSchlick(reflectance, StdMax(zero, Dot3(wo, m)));
    const V3 value = Mul3(f, hn::Div(hn::Mul(D, g2), hn::Mul(hn::Mul(hn::Set(d, 4.0f), wo.z), wi.z)));
    *f_cos = Select3(ok, Mul3(value, hn::Abs(wi_in.z)), {zero, zero, zero});
    const VF g1 = hn::Div(one, hn::Add(one, lambda_o));
    *pdf = hn::IfThenElseZero(ok, hn::Div(hn::Mul(g1, D), hn::Mul(hn::Set(d, 4.0f), wo.z)));
  }

  // sample_visible_normal (Heitz 2018), wo in the upper hemisphere.
  HWY_INLINE V3 VisibleNormal(const V3& wo, VF ux, VF uy) const {
    const DF d;
    const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f);
    const V3 vh = Normalize3({hn::Mul(alpha, wo.x), hn::Mul(alpha, wo.y), wo.z});
    const VF len_sq = hn::Add(hn::Mul(vh.x, vh.x), hn::Mul(vh.y, vh.y));
    const V3 t1 = Select3(hn::Gt(len_sq, zero), Div3({hn::Neg(vh.y), vh.x, zero}, hn::Sqrt(len_sq)), {one, zero, zero});
    const V3 t2 = Cross3(vh, t1);
    const VF r = hn::Sqrt(ux);
    VF c, s_phi;
    CosSin2Pi(uy, &c, &s_phi);
    const VF p1 = hn::Mul(r, c);
    const VF s = hn::Mul(hn::Set(d, 0.5f), hn::Add(one, vh.z));
    const VF p2 = hn::Add(hn::Mul(hn::Sub(one, s), SafeSqrt(hn::Sub(one, hn::Mul(p1, p1)))), hn::Mul(hn::Mul(s, r), s_phi));
    const V3 nh = Add3(Add3(Mul3(t1, p1), Mul3(t2, p2)),
                       Mul3(vh, SafeSqrt(hn::Sub(hn::Sub(one, hn::Mul(p1, p1)), hn::Mul(p2, p2)))));
    return Normalize3({hn::Mul(alpha, nh.x), hn::Mul(alpha, nh.y), StdMax(zero, nh.z)});
  }

  // sample(wo, u_lobe, u) (one lobe: u_lobe unused): where the mask holds, wi (local), the weight
  // f |cos| / pdf (F G2 / G1) and the pdf.
  HWY_INLINE MF Sample(const V3& wo_in, VF ux, VF uy, V3* wi_out, V3* weight, VF* pdf) const {
    const DF d;
    const VF zero = hn::Zero(d), one = hn::Set(d, 1.0f), two = hn::Set(d, 2.0f);
    const MF flip = hn::Lt(wo_in.z, zero);
    const V3 wo = Flip(wo_in, flip);
    const V3 m = VisibleNormal(wo, ux, uy);
    const V3 wi = Add3(Neg3(wo), Mul3(m, hn::Mul(two, Dot3(wo, m))));  // reflect(wo, m)
    // pdf(wo, wi) of the upper-hemisphere pair.
    V3 h = Add3(wo, wi);
    const MF h_ok = hn::Ne(Dot3(h, h), zero);
    h = Normalize3(h);
    const VF lambda_o = Lambda(wo), lambda_i = Lambda(wi);
    const VF g1 = hn::Div(one, hn::Add(one, lambda_o));
    const MF same = hn::Gt(hn::Mul(wo.z, wi.z), zero);
    *pdf = hn::IfThenElseZero(hn::And(same, h_ok), hn::Div(hn::Mul(g1, Distribution(h)), hn::Mul(hn::Set(d, 4.0f), wo.z)));
    const VF g2 = hn::Div(one, hn::Add(hn::Add(one, lambda_o), lambda_i));
    *weight = Mul3(FresnelSchlick(reflectance, StdMax(zero, Dot3(wo, m))), hn::Div(g2, g1));
    *wi_out = Flip(wi, flip);
    return hn::And(hn::And(hn::Ne(wo_in.z, zero), hn::Gt(wi.z, zero)), hn::Gt(*pdf, zero));
  }
};

}  // namespace snell::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#endif  // SNELL_MATERIALS_ROUGH_CONDUCTOR_INL_H_
