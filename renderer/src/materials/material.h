// The material interface. Every vector is in the local shading frame: z is the
// shading normal on the surface's front side; wo points toward where the path
// came from, wi toward where it goes next.
//
// Materials return the symmetric (flux) part of scattering only. The two
// non-symmetric factors belong to the integrators, which know what they carry:
// - the (eta_wo / eta_wi)^2 radiance scaling at refraction (path tracer only,
//   Veach §5.2): each refracting sample reports eta_ratio = eta_wo / eta_wi;
// - the shading-normal correction for adjoint transport (photons, Veach §5.3),
//   which needs the geometric normal.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

#include "core/math.h"
#include "core/sampler.h"

namespace snell {

enum LobeFlags : uint8_t {
  kReflection = 1,
  kTransmission = 2,
  kDiffuse = 4,
  kGlossy = 8,
  kSpecular = 16,
};

struct BsdfSample {
  Rgb weight;             // f * |cos theta_i| / pdf (for a delta lobe: its weight / choice probability)
  Vec3 wi;                // local frame
  float pdf = 0;          // solid-angle density; for a delta lobe the probability of choosing it
  uint8_t lobe = 0;       // LobeFlags of the sampled lobe
  float eta_ratio = 1;    // eta on wo's side / eta on wi's side; 1 for reflection
  bool is_delta() const { return lobe & kSpecular; }
};

// One deterministic branch of a delta (specular) material: a mirror has one,
// a dielectric two (reflection and refraction), or one under total internal
// reflection. Splitting traces all of them.
struct SpecularBranch {
  Vec3 wi;
  Rgb weight;           // symmetric throughput factor (Fresnel times tint)
  float fresnel_share;  // this branch's share of the Fresnel split; shares sum to 1
  uint8_t lobe = 0;
  float eta_ratio = 1;
};

// Every material kind and its parameters as plain data, for the path tracer's
// vector kernels (integrators/path_kernels.h), which evaluate a whole batch of
// hits on one kind at once.
enum class MaterialKind : uint8_t {
  Diffuse,
  Conductor,
  RoughConductor,
  Dielectric,
  Other,  // a material the kernels do not know: shaded by its scalar code
};
struct MaterialParams {
  MaterialKind kind = MaterialKind::Other;
  Rgb reflectance;           // diffuse albedo, or a conductor's reflectance at normal incidence
  float alpha = 0;           // rough conductor: GGX alpha
  float interior_ior = 1;    // dielectric: index behind the surface
  float exterior_ior = 1;    // dielectric: index in front of it
};

class Material {
 public:
  virtual ~Material() = default;
  virtual std::string_view kind() const = 0;
  virtual MaterialParams params() const { return {}; }
  // True for delta distributions (mirror, smooth dielectric): no eval, no NEE,
  // no photon storage.
  virtual bool is_specular() const = 0;

  // f(wo, wi) without the cosine; zero for specular materials.
  virtual Rgb eval(Vec3 wo, Vec3 wi) const = 0;
  // Solid-angle density of sample() producing wi; zero for specular materials.
  virtual float pdf(Vec3 wo, Vec3 wi) const = 0;
  // Sample wi. u_lobe chooses between lobes (dielectric: reflect or refract by
  // Fresnel, i.e. Russian roulette on the branch); u is for the direction.
  virtual std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const = 0;

  // Specular materials: all branches at once. Returns how many (0..2).
  virtual int specular_branches(Vec3 wo, SpecularBranch out[2]) const { return 0; }
};

inline float cos_theta(Vec3 w) { return w.z; }
inline float abs_cos_theta(Vec3 w) { return std::fabs(w.z); }
inline bool same_hemisphere(Vec3 a, Vec3 b) { return a.z * b.z > 0; }

}  // namespace snell
