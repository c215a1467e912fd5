// Numerical stability at the extremes. Each test prints what it measured.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "core/sampler.h"
#include "fresnel_reference.h"
#include "support.h"

namespace snell::test {
namespace {

// Region means of two renders agree within 4.5 combined standard errors (from
// 16 independent batches; 12 regions per comparison keep the family-wise false
// failure rate below 1e-4), plus `slack` of the mean.
double expect_same_image(const BatchedRegions& a, const BatchedRegions& b, const std::string& what,
                         double slack = 0.0) {
  double worst = 0;
  for (size_t i = 0; i < a.regions.size(); ++i) {
    const double se = std::hypot(a.regions[i].standard_error, b.regions[i].standard_error);
    const double diff = std::fabs(a.regions[i].mean - b.regions[i].mean);
    worst = std::max(worst, se > 0 ? diff / se : 0.0);
    EXPECT_LE(diff, 4.5 * se + slack * a.regions[i].mean + 1e-12) << what << " region " << i;
  }
  std::printf("%s: worst region differs by %.2f standard errors\n", what.c_str(), worst);
  return worst;
}

BatchedRegions regions(const v1::Scene& scene, const std::string& integrator = "pt", uint32_t spp = 4) {
  return render_batched(build(scene), integrator, {}, 16, spp, 4, 3);
}

// Self-intersection avoidance scales with the scene: no absolute epsilon.
class ScaleInvariance : public ::testing::TestWithParam<std::tuple<std::string, float>> {};

TEST_P(ScaleInvariance, SameImageAtAnyScale) {
  const auto& [name, s] = GetParam();
  const v1::Scene base = example_scene(name, 48, 36);
  v1::Scene scaled = base;
  scale_scene(scaled, s);
  expect_same_image(regions(base), regions(scaled), name + " scaled by " + std::to_string(s));
}

INSTANTIATE_TEST_SUITE_P(Scenes, ScaleInvariance,
                         ::testing::Combine(::testing::Values("cornell", "underwater"), ::testing::Values(1e-3f, 1e4f)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + (std::get<1>(info.param) < 1 ? "_milli" : "_ten_thousand");
                         });

v1::Scene without_water(v1::Scene scene) {
  auto* shapes = scene.mutable_shapes();
  for (int i = 0; i < shapes->size(); ++i)
    if ((*shapes)[i].material().has_dielectric()) {
      shapes->DeleteSubrange(i, 1);
      break;
    }
  return scene;
}

void set_water_ior(v1::Scene& scene, float ior) {
  for (auto& shape : *scene.mutable_shapes())
    if (shape.material().has_dielectric()) shape.mutable_material()->mutable_dielectric()->set_ior(ior);
}

TEST(IorExtremes, NearlyOneIsInvisible) {
  v1::Scene scene = example_scene("underwater", 48, 36);
  set_water_ior(scene, 1.0f + 1e-4f);
  // Without the interface the light reaches the floor by NEE; with it only by
  // BSDF sampling, which is noisier: more samples for that side.
  const BatchedRegions with = render_batched(build(scene), "pt", {}, 16, 32, 4, 3);
  const BatchedRegions without = render_batched(build(without_water(scene)), "pt", {}, 16, 4, 4, 3);
  EXPECT_EQ(with.record.nonfinite_samples(), 0u);
  // Slack 0.1%: the interface still reflects F(1.0001) ~ 1e-9 and scales by (1.0001)^2.
  expect_same_image(with, without, "ior 1.0001 vs no interface", 1e-3);
}

// --- Expected images under a uniform sky ---------------------------------------
// With a sky of radiance L everywhere and one flat surface, every path ends in
// the sky, so each pixel's expected value is a closed form in the cosine at
// which its rays meet the surface. The tests below integrate that form over
// each pixel (the jitter is uniform in the pixel) with the camera of
// scene.proto in double (PinholeReference), and compare.
constexpr double kSky = 0.75;

// What one ray is expected to return: its value, the float allowance for it
// (how far the renderer's float arithmetic may move it; see each use), and,
// where it is known in closed form, the variance of one sample and the jump a
// rare branch makes in one sample's value (else 0).
struct RayExpectation {
  double value = 0, allowance = 0, variance = 0, jump = 0;
};
struct PixelExpectation {
  bool valid = false;  // false: the pixel is left out (see the caller)
  double value = 0, allowance = 0, variance = 0, jump = 0;
};

// Mean over the pixel of expect(direction) on a sub x sub midpoint grid.
template <class Expect>
PixelExpectation pixel_mean(const PinholeReference& camera, int x, int y, int sub, const Expect& expect) {
  PixelExpectation p{true, 0, 0, 0, 0};
  for (int j = 0; j < sub; ++j)
    for (int i = 0; i < sub; ++i) {
      const RayExpectation r = expect(camera.direction(x + (i + 0.5) / sub, y + (j + 0.5) / sub));
      p.value += r.value / (sub * sub);
      p.allowance += r.allowance / (sub * sub);
      p.variance += r.variance / (sub * sub);  // a lower bound of the pixel's (total variance)
      p.jump = std::max(p.jump, r.jump);
    }
  return p;
}

// The render against the expectation, on channel 0 (the scenes are grey, so
// the channels are equal and not independent). The image mean must lie within
// 4.5 standard errors of its expected value (from the pixels' variances of the
// mean: the pixels are independent estimates, the photon maps here being
// empty) plus the float allowance; with per_pixel, so must every pixel, within
// 5 of its own standard errors. Per pixel is asked only where a sample varies
// with the jitter alone (the Owen-scrambled points put the mean well inside
// the i.i.d. standard error) or not at all: a pixel whose samples all agree
// has variance 0, and where the integrand is deterministic the float
// allowance alone is the tolerance. A rare branch may not show up in the samples at all, so where the
// variance of a sample is known, it bounds the estimate from below; and where
// it is expected only a few times, the normal tail understates the chance of
// seeing it twice more than expected (Poisson), so the image mean may also
// move by two such jumps.
void expect_image(const RenderResult& r, const std::vector<PixelExpectation>& expected, bool per_pixel,
                  const std::string& what) {
  double got = 0, want = 0, var = 0, allowance = 0, worst = 0, jump = 0, samples = 0;
  int n = 0;
  for (size_t i = 0; i < expected.size(); ++i) {
    const PixelExpectation& e = expected[i];
    if (!e.valid) continue;
    const double v = r.stats.rgb[3 * i];
    const double se = std::sqrt(std::max(double(r.stats.variance[3 * i]), e.variance / r.stats.samples[i]));
    got += v;
    want += e.value;
    var += se * se;
    allowance += e.allowance;
    jump = std::max(jump, e.jump);
    samples += r.stats.samples[i];
    ++n;
    worst = std::max(worst, std::fabs(v - e.value) / e.value);
    if (per_pixel) {
      EXPECT_NEAR(v, e.value, 5 * se + e.allowance) << what << " pixel " << i;
    }
  }
  ASSERT_GT(n, 0) << what;
  const double se = std::sqrt(var) / n;
  got /= n, want /= n, allowance = allowance / n + 2 * jump / samples;
  std::printf("%s: %d pixels, mean %.6f expected %.6f (standard error %.2e, allowance %.2e); worst pixel %.2e relative\n",
              what.c_str(), n, got, want, se, allowance, worst);
  EXPECT_NEAR(got, want, 4.5 * se + allowance) << what;
  EXPECT_EQ(r.record.nonfinite_samples(), 0u) << what;
}

// IOR 10 under a uniform sky: one interface, a 200 x 200 quad at y = 0 with
// IOR 10 below it (its normal, +y, faces the air). Each camera ray meets it
// once at cos c; its branches both end in the sky:
// - from the air: L (F + (1 - F) / 10^2), the refracted branch losing the
//   factor (1/10)^2 as it enters the dense side;
// - from inside, within Snell's window (5.74 deg of the normal):
//   L (F + (1 - F) 10^2), as in TransmittedRadiance, but at IOR 10;
// - from inside past the critical angle: L exactly (total internal reflection).
// F is the independent angle-form reference. The renderer's F is float: the
// Fresnel sweep's tolerance (float_tolerance) times the spread |1 - k| between
// the two branch values bounds what it can move a ray's value, plus 1e-6 of it
// for the float products. The camera paths never meet a diffuse surface, so
// the path tracer traces a branch for sure when its share of the split budget
// (4) is at least one ray; here F stays below 0.67 (it falls from 81/121 at
// normal incidence towards Brewster's angle in both views), so both branches
// are traced and only the jitter is random. The photon mapper picks one
// branch by Fresnel, so its pixels are noisy and only its image mean is
// compared.
std::string ior10_scene(const char* camera) {
  return std::string(R"({"camera": )") + camera + R"(,
    "shapes": [{"quad": {"corner": [-100, 0, 100], "edge_u": [200, 0, 0], "edge_v": [0, 0, -200]},
                "material": {"dielectric": {"ior": 10, "exterior_ior": 1}}}],
    "lights": [{"environment": {"radiance": [0.75, 0.75, 0.75]}}]})";
}

TEST(IorExtremes, TenMatchesTheFresnelWeightedSky) {
  struct View {
    const char* name;
    const char* camera;
    double n_from, n_to;  // indices on the camera's side and across
  };
  const View views[] = {
      {"from the air at 45 deg",
       R"({"position": [0, 1, 0], "look_at": [0, 0, -1], "fov_deg": 10, "width": 16, "height": 16})", 1, 10},
      {"from inside through Snell's window",
       R"({"position": [0, -1, 0], "look_at": [0, 0, 0], "up": [0, 0, -1], "fov_deg": 6, "width": 16, "height": 16})",
       10, 1},
      {"from inside past the critical angle",
       R"({"position": [0, -1, 0], "look_at": [0, 0, -0.58], "up": [0, 0, -1], "fov_deg": 10, "width": 16, "height": 16})",
       10, 1},
  };
  for (const View& v : views) {
    const v1::Scene scene = scene_from_json(ior10_scene(v.camera));
    const PinholeReference camera(scene.camera());
    const double k = (v.n_from / v.n_to) * (v.n_from / v.n_to);  // radiance factor of the refracted branch
    std::vector<PixelExpectation> expected;
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x)
        expected.push_back(pixel_mean(camera, x, y, 16, [&](Vec3d d) {
          const double c = std::fabs(d.y);
          const double f = fresnel_angle_form(c, v.n_from, v.n_to);
          if (f < 1) {
            EXPECT_LT(f, 0.75) << "both branches must get a ray of the split budget of 4";
          }
          const double value = kSky * (f + (1 - f) * k);
          return RayExpectation{value, float_tolerance(c, v.n_from, v.n_to) * std::fabs(1 - k) * kSky + 1e-6 * value};
        }));
    expect_image(render(build(scene), "pt", 16, {{"split", "4"}}), expected, true, std::string("pt ior 10 ") + v.name);
    expect_image(render(build(scene), "pm", 64, {{"photons_per_pass", "1000"}}), expected, false,
                 std::string("pm ior 10 ") + v.name);
  }
}

// The pool at IOR 10: diffuse walls and a floor under a very dense surface,
// lit from above. No closed form; the check is that nothing non-finite
// reaches the film (the counters are exact: each NaN or Inf sample is counted).
TEST(IorExtremes, TenInThePoolStaysFinite) {
  v1::Scene scene = example_scene("underwater", 48, 36);
  set_water_ior(scene, 10.0f);
  const RenderResult r = render(build(scene), "pt", 16);
  EXPECT_EQ(r.record.nonfinite_samples(), 0u);
  const RenderResult p = render(build(scene), "pm", 2, {{"photons_per_pass", "20000"}});
  EXPECT_EQ(p.record.nonfinite_samples(), 0u);
  std::printf("pool at ior 10: pt mean %.5f, pm mean %.5f\n", image_mean(r.stats).mean, image_mean(p.stats).mean);
}

void expect_all_finite(const RenderResult& r, const std::string& what) {
  EXPECT_EQ(r.record.nonfinite_samples(), 0u) << what;
  size_t bad = 0;
  for (float v : r.stats.rgb) bad += !std::isfinite(v) || v < 0;
  EXPECT_EQ(bad, 0u) << what;
}

// Directional albedo of the GGX rough conductor (Walter et al. 2007's D,
// Smith's height-correlated masking-shadowing G2 = 1 / (1 + Lambda(wo) +
// Lambda(wi)) (Heitz 2014), Schlick's Fresnel on wo.m), written here in double
// from those formulas, not from the renderer: the light a uniform sky of
// radiance 1 reflects toward wo at cos c,
//   A(c) = int F(wo.m) D(m) G2(wo, wi) (wo.m) / c dm,   wi = reflect(wo, m) above the surface
// (the reflection Jacobian dwi = 4 (wo.m) dm cancels the 1 / (4 c cos_i) of the
// BRDF and the cos_i). m is drawn on a grid through GGX's inverse CDF:
// tan^2 theta_m = alpha^2 u / (1 - u) makes D(m) cos theta_m dm = du dphi /
// 2pi, and u = 1 - s^2 takes the 1 / cos theta_m left in the integrand, which
// is singular at u = 1, into a smooth function of s. A 512^2 midpoint grid is
// within 1e-4 of a 2048^2 one for c <= 1e-2.
double ggx_albedo(double c, double alpha, double f0) {
  const int n = 512;
  const double sin_o = std::sqrt(1 - c * c), a2 = alpha * alpha;
  const auto lambda = [&](double z) { return 0.5 * (std::sqrt(1 + a2 * (1 - z * z) / (z * z)) - 1); };
  const double lambda_o = lambda(c);
  double sum = 0;
  for (int i = 0; i < n; ++i) {
    const double s = (i + 0.5) / n, tan2 = a2 * (1 - s * s) / (s * s);
    const double cos_m = 1 / std::sqrt(1 + tan2), sin_m = std::sqrt(tan2) * cos_m;
    for (int j = 0; j < n; ++j) {  // phi over [0, pi]; the integrand is even in phi
      const double phi = M_PI * (j + 0.5) / n;
      const double wo_m = sin_o * sin_m * std::cos(phi) + c * cos_m;
      const double wi_z = 2 * wo_m * cos_m - c;
      if (wo_m <= 0 || wi_z <= 0) continue;
      const double f = f0 + (1 - f0) * std::pow(1 - wo_m, 5);
      sum += f / (1 + lambda_o + lambda(wi_z)) * wo_m / (c * cos_m) * 2 * s;
    }
  }
  return sum / (double(n) * n);  // ds = 1 / n; dphi / 2pi over both halves of the circle = 1 / n
}

// The camera sits 1e-3 above a plane a kilometre long and looks along it, so
// rays meet it with cos c down to ~1e-6. Under a uniform sky L, with the
// plane the only geometry, each ray that meets it is expected to return
// - diffuse (albedo 0.6): 0.6 L, whatever c;
// - mirror (Schlick, f0 = 0.5): L (f0 + (1 - f0)(1 - c)^5);
// - rough conductor (GGX, alpha = 0.05, f0 = 0.5): L A(c) from ggx_albedo,
//   tabulated over log c (A is within 0.5% of its c -> 0 limit here, and
//   linear interpolation on 4 points a decade adds < 1e-5);
// - dielectric 1.5 from above: L (F + (1 - F) / 1.5^2), F the angle form;
// and a ray above the horizon L exactly. Float allowances: 1e-6 of the value
// (float products); for the dielectric also the Fresnel sweep's float
// tolerance times the spread of the branch values; for GGX 1e-3 of the value
// for the quadrature and the table. A pixel is compared if all its rays on an
// inclusive 9 x 9 grid (edges and corners included) meet the plane well
// inside it, or all miss it (the one row that straddles the far edge is left out).
TEST(GeometricExtremes, GrazingIncidence) {
  constexpr double kHeight = 0.001, kFar = 2000, kHalfWidth = 1000;
  std::vector<std::pair<double, double>> ggx_table;  // (log c, A)
  for (double lc = -7; lc <= -2 + 1e-9; lc += 0.25) ggx_table.push_back({lc, ggx_albedo(std::pow(10, lc), 0.05, 0.5)});
  const auto ggx = [&](double c) {
    const double lc = std::clamp(std::log10(c), -7.0, -2.0);
    const size_t i = std::min(ggx_table.size() - 2, size_t((lc + 7) / 0.25));
    const double t = (lc - ggx_table[i].first) / 0.25;
    return ggx_table[i].second * (1 - t) + ggx_table[i + 1].second * t;
  };
  struct Case {
    const char* material;
    std::function<RayExpectation(double c, bool pm)> on_plane;
  };
  const double k_glass = 1 / (1.5 * 1.5);
  const std::vector<Case> cases = {
      {R"({"diffuse": {"reflectance": [0.6, 0.6, 0.6]}})",
       [](double, bool) { return RayExpectation{0.6 * kSky, 1e-6 * kSky}; }},
      {R"({"conductor": {"reflectance": [0.5, 0.5, 0.5]}})",
       [](double c, bool) {
         const double v = kSky * (0.5 + 0.5 * std::pow(1 - c, 5));
         return RayExpectation{v, 1e-6 * v};
       }},
      {R"({"rough_conductor": {"roughness": 0.05, "reflectance": [0.5, 0.5, 0.5]}})",
       [&](double c, bool) {
         const double v = kSky * ggx(c);
         return RayExpectation{v, 1e-3 * v};
       }},
      {R"({"dielectric": {"ior": 1.5}})",
       [&](double c, bool pm) {
         const double f = fresnel_angle_form(c, 1, 1.5), v = kSky * (f + (1 - f) * k_glass);
         // Near grazing 1 - F ~ 1e-3 and the refracted branch is rare: the
         // photon mapper takes it with probability 1 - F (value k L instead of
         // L); the path tracer traces it with probability p = 4 (1 - F) (split
         // 4) at weight 1 / p.
         const double t = (1 - f) * k_glass * kSky, p = std::min(1.0, 4 * (1 - f));
         const double variance = pm ? f * (1 - f) * std::pow((1 - k_glass) * kSky, 2) : t * t * (1 - p) / p;
         const double jump = pm ? (1 - k_glass) * kSky : t / p;
         return RayExpectation{v, float_tolerance(c, 1, 1.5) * (1 - k_glass) * kSky + 1e-6 * v, variance, jump};
       }},
  };
  // 1: meets the plane well inside it, -1: misses it clearly, 0: near its far edge.
  const auto classify = [&](Vec3d d) {
    if (d.y >= 0) return -1;
    const double t = kHeight / -d.y, x = t * d.x, z = t * d.z;
    if (z > -kFar * 0.999 && std::fabs(x) < kHalfWidth * 0.999) return 1;
    if (z < -kFar * 1.001 || std::fabs(x) > kHalfWidth * 1.001) return -1;
    return 0;
  };
  for (const Case& m : cases) {
    const std::string json = std::string(R"({
      "camera": {"position": [0, 0.001, 0], "look_at": [0, 0, -1000], "fov_deg": 0.2, "width": 16, "height": 16},
      "shapes": [{"quad": {"corner": [-1000, 0, 0], "edge_u": [2000, 0, 0], "edge_v": [0, 0, -2000]},
                  "material": )") + m.material + R"(}],
      "lights": [{"environment": {"radiance": [0.75, 0.75, 0.75]}}]})";
    const v1::Scene scene = scene_from_json(json);
    const PinholeReference camera(scene.camera());
    std::vector<int> kind;  // per pixel: 1 plane, -1 sky, 0 left out
    for (int y = 0; y < 16; ++y)
      for (int x = 0; x < 16; ++x) {
        int lo = 1, hi = -1;
        for (int j = 0; j <= 8; ++j)
          for (int i = 0; i <= 8; ++i) {
            const int c = classify(camera.direction(x + i / 8.0, y + j / 8.0));
            lo = std::min(lo, c), hi = std::max(hi, c);
          }
        kind.push_back(lo == 1 ? 1 : (hi == -1 ? -1 : 0));
      }
    EXPECT_EQ(std::count(kind.begin(), kind.end(), 1), 128) << "the lower 8 rows see the plane";
    EXPECT_EQ(std::count(kind.begin(), kind.end(), -1), 112) << "the upper 7 rows see the sky";
    const auto built = build(scene);
    for (const bool pm : {false, true}) {
      const RenderResult r =
          pm ? render(built, "pm", 16, {{"photons_per_pass", "2000"}}) : render(built, "pt", 32, {{"split", "4"}});
      const std::string what = std::string(pm ? "pm" : "pt") + " grazing " + m.material;
      expect_all_finite(r, what);
      // Row by row: the rows see the plane at cosines a decade apart.
      for (int y = 8; y < 16; ++y) {
        std::vector<PixelExpectation> row(kind.size());
        for (int x = 0; x < 16; ++x)
          if (kind[16 * y + x] == 1)
            row[16 * y + x] = pixel_mean(camera, x, y, 8, [&](Vec3d d) { return m.on_plane(-d.y, pm); });
        expect_image(r, row, false, what + " row " + std::to_string(y));
      }
      std::vector<PixelExpectation> sky(kind.size());
      for (size_t i = 0; i < kind.size(); ++i)
        if (kind[i] == -1) sky[i] = {true, kSky, 1e-6 * kSky, 0, 0};
      expect_image(r, sky, true, what + " sky");
    }
  }
}

// Zero-area triangles (a repeated vertex, collinear vertices) and zero-area
// lights are dropped at load; nothing divides by their area.
TEST(GeometricExtremes, DegenerateTrianglesAndZeroAreaLights) {
  const std::string json = R"({
    "camera": {"position": [0, 1, 4], "look_at": [0, 0.5, 0], "width": 24, "height": 24},
    "shapes": [
      {"mesh": {"positions": [-1, 0, -1, 1, 0, -1, 1, 0, 1, -1, 0, 1, 0, 0, 0, 2, 0, 0],
                "indices": [0, 2, 1, 0, 3, 2, 0, 0, 1, 0, 4, 2]}},
      {"mesh": {"positions": [0, 1, 0, 1, 1, 0, 2, 1, 0], "indices": [0, 1, 2]},
       "emission": {"radiance": [5, 5, 5]}},
      {"quad": {"corner": [0, 2, 0], "edge_u": [1, 0, 0], "edge_v": [2, 0, 0]}, "emission": {"radiance": [5, 5, 5]}},
      {"sphere": {"center": [0, 3, 0], "radius": 0.5}, "emission": {"radiance": [2, 2, 2]}}]})";
  const v1::Scene scene = scene_from_json(json);
  auto built = build(scene);
  const auto& report = build_report(*built);
  std::printf("degenerate primitives dropped: %llu, area lights kept: %llu\n",
              (unsigned long long)report.degenerate_primitives(), (unsigned long long)report.area_lights());
  EXPECT_EQ(report.degenerate_primitives(), 4u);  // two in the floor, the light triangle, the light quad
  EXPECT_EQ(report.area_lights(), 1u);            // the sphere
  expect_all_finite(render(built, "pt", 8), "pt degenerate");
  expect_all_finite(render(built, "pm", 2, {{"photons_per_pass", "5000"}}), "pm degenerate");
}

void scale_emission(v1::Scene& scene, float factor) {
  for (auto& shape : *scene.mutable_shapes())
    if (shape.has_emission())
      for (float& v : *shape.mutable_emission()->mutable_radiance()) v *= factor;
}

// Every sampling decision (Russian roulette included) depends on throughput,
// never on radiance, so the paths are the same and the image scales exactly,
// up to float rounding of the products.
TEST(RadianceExtremes, ImageScalesWithTheLight) {
  for (const char* integrator : {"pt", "pm"}) {
    const v1::Scene base = example_scene("cornell", 32, 32);
    const uint64_t samples = std::string(integrator) == "pt" ? 4 : 2;
    const std::vector<std::pair<std::string, std::string>> params =
        std::string(integrator) == "pm" ? std::vector<std::pair<std::string, std::string>>{{"photons_per_pass", "20000"}}
                                        : std::vector<std::pair<std::string, std::string>>{};
    const RenderResult one = render(build(base), integrator, samples, params);
    for (float factor : {1e-6f, 1e6f}) {
      v1::Scene scene = base;
      scale_emission(scene, factor);
      const RenderResult r = render(build(scene), integrator, samples, params);
      double worst = 0;
      size_t compared = 0;
      for (size_t i = 0; i < one.stats.rgb.size(); ++i) {
        if (one.stats.rgb[i] <= 0) continue;  // a black pixel has no ratio
        worst = std::max(worst, std::fabs(r.stats.rgb[i] / factor / one.stats.rgb[i] - 1.0));
        ++compared;
      }
      std::printf("%s light x %g: worst relative deviation from the scaled image %.2e over %zu of %zu values\n",
                  integrator, factor, worst, compared, one.stats.rgb.size());
      // The camera sees only the inside of the lit box: almost every value is positive.
      EXPECT_GT(compared, one.stats.rgb.size() * 9 / 10);
      // Float products of the radiance with ~10 throughput factors: a few ulps.
      EXPECT_LT(worst, 1e-5);
      EXPECT_EQ(r.record.nonfinite_samples(), 0u);
    }
  }
}

// A pixel accumulated over 10^7 samples keeps its mean: sums are double. The
// sky is 0.7 everywhere, so every sample is the float 0.7f; a float
// accumulator would be off by ~1e-2 at this count, double by ~1e-16.
TEST(LongRuns, TenMillionSamplesKeepTheMean) {
  const std::string json = R"({
    "camera": {"position": [0, 0, 0], "look_at": [0, 0, -1], "fov_deg": 10, "width": 1, "height": 1},
    "shapes": [{"sphere": {"center": [0, 0, 50], "radius": 1}}],
    "lights": [{"environment": {"radiance": [0.7, 0.7, 0.7]}}]})";
  auto scene = build(scene_from_json(json));
  const uint64_t n = 10'000'000;
  const RenderResult r = render(scene, "pt", n, {}, 1, 1);
  const double mean = r.image.sum()[0] / double(r.image.samples()[0]);
  const double exact = double(0.7f);
  float float_sum = 0;
  for (uint64_t i = 0; i < n; ++i) float_sum += 0.7f;
  std::printf("10^7 samples: double mean error %.3e, float accumulator error %.3e\n", std::fabs(mean / exact - 1),
              std::fabs(double(float_sum) / double(n) / exact - 1));
  EXPECT_EQ(r.image.samples()[0], n);
  EXPECT_LT(std::fabs(mean / exact - 1), 1e-12);
  EXPECT_GT(std::fabs(double(float_sum) / double(n) / exact - 1), 1e-3);  // why the sums are double
}

// The same for samples that differ: TileBuffer's double sums against a long
// double reference over 10^7 values spread over six decades.
TEST(LongRuns, VaryingSamplesKeepTheMean) {
  TileBuffer buffer({0, 0, 1, 1});
  Sampler sampler(3, Stream::Test, 0, 0);
  long double reference = 0;
  const uint64_t n = 10'000'000;
  for (uint64_t i = 0; i < n; ++i) {
    const float v = std::pow(10.0f, 6.0f * sampler.at_index(i).next_1d() - 3.0f);
    buffer.add(0, 0, i, v, v, v);
    reference += v;
  }
  const long double exact = reference / n;
  const double error = std::fabs(double((buffer.sum()[0] / double(n) - exact) / exact));
  std::printf("10^7 varying samples: relative error of the mean %.3e\n", error);
  EXPECT_LT(error, 1e-10);
}

}  // namespace
}  // namespace snell::test
