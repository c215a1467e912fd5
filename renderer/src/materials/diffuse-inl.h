// Vector lanes of Diffuse (diffuse.h) for the path tracer's kernels, included
// once per Highway target; operation for operation the scalar code.
#if defined(SNELL_MATERIALS_DIFFUSE_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef SNELL_MATERIALS_DIFFUSE_INL_H_
#undef SNELL_MATERIALS_DIFFUSE_INL_H_
#else
#define SNELL_MATERIALS_DIFFUSE_INL_H_
#endif

#include "core/simd-inl.h"

HWY_BEFORE_NAMESPACE();
namespace snell::HWY_NAMESPACE {

struct DiffuseLanes {
  V3 reflectance;

  // eval(wo, wi) * |cos theta_i| and pdf(wo, wi), local frame.
  HWY_INLINE void Eval(const V3& wo, const V3& wi, V3* f_cos, VF* pdf) const {
    const DF d;
    const VF zero = hn::Zero(d);
    const MF same = hn::Gt(hn::Mul(wo.z, wi.z), zero);
    const VF cos_i = hn::Abs(wi.z);
    *f_cos = Select3(same, Mul3(Mul3(reflectance, hn::Set(d, kInvPi)), cos_i), {zero, zero, zero});
    *pdf = hn::IfThenElseZero(same, CosineHemispherePdf(cos_i));
  }

  // sample(wo, u_lobe, u) (one lobe: u_lobe unused): where the mask holds, wi (local), the weight
  // f |cos| / pdf and the pdf.
  HWY_INLINE MF Sample(const V3& wo, VF ux, VF uy, V3* wi, V3* weight, VF* pdf) const {
    const DF d;
    const VF zero = hn::Zero(d);
    *wi = SampleCosineHemisphere(ux, uy);
    wi->z = hn::IfThenElse(hn::Lt(wo.z, zero), hn::Neg(wi->z), wi->z);
    *pdf = CosineHemispherePdf(hn::Abs(wi->z));
    *weight = reflectance;  // (R / pi) cos / (cos / pi)
    return hn::And(hn::Ne(wo.z, zero), hn::Not(hn::Le(*pdf, zero)));
  }
};

}  // namespace snell::HWY_NAMESPACE
HWY_AFTER_NAMESPACE();

#endif  // SNELL_MATERIALS_DIFFUSE_INL_H_
