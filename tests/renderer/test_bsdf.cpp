// Every BSDF's sampling against its pdf (pbrt-v4 / Mitsuba 3 style chi-square
// test), the per-sample consistency of weight, pdf and eval, the normalisation
// of pdf and of the microfacet distribution, energy (white furnace),
// reciprocity, and the delta materials (mirror, smooth dielectric).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "fresnel_reference.h"
#include "chi2.h"
#include "core/fresnel.h"
#include "materials/conductor.h"
#include "materials/dielectric.h"
#include "materials/diffuse.h"
#include "materials/rough_conductor.h"

namespace snell {
namespace {

using test::GaussLegendre;
using test::pearson_chi2;
using test::sidak_alpha;

constexpr double kPiD = 3.14159265358979323846;

// Independent uniform numbers for the statistical tests (the renderer's Sobol
// sampler is stratified, so its counts would be too even for Pearson's test).
struct Rng {
  std::mt19937_64 engine;
  explicit Rng(uint64_t seed) : engine(seed) {}
  float next() { return float(engine() >> 40) * 0x1p-24f; }  // 24 bits, in [0, 1)
  Vec2f next_2d() { return {next(), next()}; }
};

Vec3 spherical(double theta, double phi, bool back) {
  const double z = std::cos(theta) * (back ? -1 : 1);
  return {float(std::sin(theta) * std::cos(phi)), float(std::sin(theta) * std::sin(phi)), float(z)};
}

// --- The histogram grid ---------------------------------------------------------
// Cells are rectangles in (cos theta, phi), where solid angle is dz dphi, so the
// expected count of a cell is N times the integral of pdf over its rectangle,
// with no Jacobian. The cos theta edges are placed at equal steps of theta
// (pi / 160 = 1.125 deg for the chi-square histogram; pbrt-v4's chi2 test also
// bins in theta): equal steps in cos theta would put a whole narrow lobe at
// normal incidence (alpha = 0.05 spans 1 - cos(0.1) = 0.005 in cos theta)
// into one row. The edge at the horizon is exactly z = 0, where reflection
// lobes end and the pdf jumps to 0, so no cell straddles a discontinuity.
struct Grid {
  int n_theta, n_phi;
  std::vector<double> z_edge;  // descending: z_edge[0] = 1, z_edge[n_theta] = -1
  Grid(int theta_rows, int phi_columns) : n_theta(theta_rows), n_phi(phi_columns), z_edge(theta_rows + 1) {
    for (int i = 0; i <= n_theta; ++i) z_edge[i] = std::cos(kPiD * i / n_theta);
    z_edge[0] = 1;
    z_edge[n_theta / 2] = 0;
    z_edge[n_theta] = -1;
  }
  int cells() const { return n_theta * n_phi; }
  int cell(Vec3 w) const {
    const double len = std::sqrt(double(w.x) * w.x + double(w.y) * w.y + double(w.z) * w.z);
    const double z = std::clamp(w.z / len, -1.0, 1.0);
    // Row: the i with z_edge[i] >= z > z_edge[i + 1] (z = 1 goes to row 0).
    int lo = 0, hi = n_theta;
    while (hi - lo > 1) {
      const int mid = (lo + hi) / 2;
      if (z_edge[mid] >= z) lo = mid;
      else hi = mid;
    }
    double phi = std::atan2(double(w.y), double(w.x));
    if (phi < 0) phi += 2 * kPiD;
    const int col = std::min(n_phi - 1, int(phi / (2 * kPiD) * n_phi));
    return lo * n_phi + col;
  }
  // Integral of f(direction) over every cell, adaptively (see adaptive_integrate):
  // tol(cell_estimate) gives each cell's absolute tolerance.
  template <class F, class Tol>
  std::vector<test::AdaptiveIntegral> integrate(F&& f, Tol&& tol, double rel_floor = 1e-6) const {
    std::vector<test::AdaptiveIntegral> out(cells());
    const auto g = [&](double z, double phi) {
      const double s = std::sqrt(std::max(0.0, 1 - z * z));
      return double(f(Vec3{float(s * std::cos(phi)), float(s * std::sin(phi)), float(z)}));
    };
    static const GaussLegendre first_look(12);
    for (int r = 0; r < n_theta; ++r)
      for (int c = 0; c < n_phi; ++c) {
        const double phi0 = 2 * kPiD * c / n_phi, phi1 = 2 * kPiD * (c + 1) / n_phi;
        const double estimate = first_look.integrate(g, z_edge[r + 1], z_edge[r], phi0, phi1);
        // Depth 7: a cell can be resolved down to 1/128 of its side (3e-4 rad
        // in phi for the histogram grid), finer than the thinnest lobe tested
        // (alpha = 0.05 at 89 deg: about 2 alpha cos(89 deg) = 2e-3 rad wide).
        test::adaptive_integrate(g, z_edge[r + 1], z_edge[r], phi0, phi1, tol(estimate), 7, out[r * n_phi + c],
                                 rel_floor);
      }
    return out;
  }
  template <class F>
  double integrate_total(F&& f, double tol_per_cell, double rel_floor, double* error = nullptr,
                         int* unresolved = nullptr) const {
    double sum = 0, err = 0;
    int bad = 0;
    for (const auto& c : integrate(f, [&](double) { return tol_per_cell; }, rel_floor)) {
      sum += c.value;
      err += c.error;
      bad += c.unresolved;
    }
    if (error) *error = err;
    if (unresolved) *unresolved = bad;
    return sum;
  }
};

const Grid& histogram_grid() {
  static const Grid g(160, 160);
  return g;
}
// For integrals that are not histograms: a coarse base grid, refined adaptively.
const Grid& integration_grid() {
  static const Grid g(40, 40);
  return g;
}

// FNV-1a of the case name: a fixed, portable seed per case.
uint64_t name_seed(const std::string& name) {
  uint64_t h = 0xcbf29ce484222325ull;
  for (const char ch : name) h = (h ^ uint8_t(ch)) * 0x100000001b3ull;
  return h;
}

double rel_err(double a, double b) { return std::fabs(a - b) / std::max({std::fabs(a), std::fabs(b), 1e-30}); }

// --- The chi-square test of one material at one wo ----------------------------------

struct Chi2Report {
  test::Chi2Result chi2;         // on the 160 x 160 histogram: resolves narrow lobes
  test::Chi2Result chi2_coarse;  // the same counts merged 8 x 4 into 20 x 40 cells: more power for broad errors
  double pdf_integral = 0;           // integral of pdf over the sphere
  double declined = 0, declined_expected = 0;  // fraction of sample() calls that return nothing
  double integration_sigma = 0;      // worst cell: integration error bound / Poisson sigma
  double integration_total = 0;      // sum of the cells' error bounds (probability)
  int unresolved = 0;
  double albedo = 0, albedo_error = 0;  // integral of eval * |cos| (green channel)
  double mc_albedo = 0, mc_se = 0;      // mean sample weight and its standard error
  double worst_weight = 0, worst_pdf = 0, worst_len = 0;
  int wrong_side = 0, non_finite = 0;
};

Chi2Report run_chi2(const Material& material, Vec3 wo, int n, uint64_t seed) {
  Chi2Report rep;
  const Grid& g = histogram_grid();
  // Expected counts: N times the integral of pdf() over every cell, adaptively
  // to an error below 2% of the cell's Poisson standard deviation sqrt(N p),
  // so integration moves no term of the statistic by more than ~0.04 of its
  // expected value of 1 (the bound reported is conservative: see chi2.h).
  const auto cells = g.integrate([&](Vec3 wi) { return material.pdf(wo, wi); },
                                 [&](double p) { return 0.02 * std::sqrt(std::max(n * p, 1.0)) / n; });
  std::vector<double> expected(g.cells() + 1), observed(g.cells() + 1, 0.0);
  for (int i = 0; i < g.cells(); ++i) {
    rep.pdf_integral += cells[i].value;
    expected[i] = n * cells[i].value;
    rep.integration_sigma =
        std::max(rep.integration_sigma, n * cells[i].error / std::sqrt(std::max(expected[i], 1.0)));
    rep.unresolved += cells[i].unresolved;
    rep.integration_total += cells[i].error;
  }
  // The last cell holds the samples that sample() declines (a microfacet
  // reflection that points below the horizon): their expected count is the
  // mass the pdf does not cover.
  expected[g.cells()] = n * std::max(0.0, 1 - rep.pdf_integral);
  rep.declined_expected = expected[g.cells()] / n;

  // Albedo by integrating eval * |cos| (absolute tolerance 1e-7 per cell of
  // 12800 lit ones, or 1e-5 of the cell's value: far below the Monte Carlo
  // error of ~2e-4 it is compared with).
  rep.albedo = g.integrate_total([&](Vec3 wi) { return material.eval(wo, wi).g * std::fabs(wi.z); }, 1e-7, 1e-5,
                                 &rep.albedo_error);

  // Draw the samples; check each one against eval and pdf on the way.
  Rng rng(seed);
  double sum_w = 0, sum_w2 = 0;
  for (int k = 0; k < n; ++k) {
    const float u_lobe = rng.next();
    const Vec2f u = rng.next_2d();
    const auto s = material.sample(wo, u_lobe, u);
    if (!s) {
      observed[g.cells()] += 1;
      continue;
    }
    observed[g.cell(s->wi)] += 1;
    if (!is_finite(s->wi) || !s->weight.is_finite() || !std::isfinite(s->pdf)) ++rep.non_finite;
    if (!same_hemisphere(wo, s->wi)) ++rep.wrong_side;
    rep.worst_len = std::max(rep.worst_len, std::fabs(double(length(s->wi)) - 1));
    // pdf(wo, wi) must be the density sample() reports.
    const float p = material.pdf(wo, s->wi);
    rep.worst_pdf = std::max(rep.worst_pdf, rel_err(p, s->pdf));
    // weight = f * |cos theta_i| / pdf, per channel.
    const Rgb f = material.eval(wo, s->wi);
    for (int ch = 0; ch < 3; ++ch)
      rep.worst_weight = std::max(rep.worst_weight, rel_err(s->weight[ch], double(f[ch]) * std::fabs(s->wi.z) / p));
    sum_w += s->weight.g;
    sum_w2 += double(s->weight.g) * s->weight.g;
  }
  rep.declined = observed[g.cells()] / n;
  rep.mc_albedo = sum_w / n;
  rep.mc_se = std::sqrt(std::max(0.0, sum_w2 / n - rep.mc_albedo * rep.mc_albedo) / n);
  rep.chi2 = pearson_chi2(observed, expected, 5);
  // The coarse test: merge blocks of 8 theta rows x 4 phi columns (9 x 9 deg).
  const int rows = g.n_theta / 8, cols = g.n_phi / 4;
  std::vector<double> coarse_obs(rows * cols + 1, 0.0), coarse_exp(rows * cols + 1, 0.0);
  for (int i = 0; i < g.cells(); ++i) {
    const int j = (i / g.n_phi / 8) * cols + (i % g.n_phi) / 4;
    coarse_obs[j] += observed[i];
    coarse_exp[j] += expected[i];
  }
  coarse_obs[rows * cols] = observed[g.cells()];
  coarse_exp[rows * cols] = expected[g.cells()];
  rep.chi2_coarse = pearson_chi2(coarse_obs, coarse_exp, 5);
  return rep;
}

// --- Chi-square cases -------------------------------------------------------------

struct Chi2Case {
  std::string name;
  float alpha;  // 0: diffuse
  float theta_deg;
  bool back;  // wo.z < 0
};

std::vector<Chi2Case> chi2_cases() {
  std::vector<Chi2Case> cases;
  for (const float theta : {30.0f, 85.0f})
    for (const bool back : {false, true})
      cases.push_back({"diffuse_" + std::to_string(int(theta)) + (back ? "_back" : "_front"), 0, theta, back});
  for (const float alpha : {0.05f, 0.2f, 0.7f})
    for (const float theta : {0.0f, 30.0f, 60.0f, 85.0f})
      for (const bool back : {false, true})
        cases.push_back({"rough" + std::to_string(int(std::lround(alpha * 100))) + "_" + std::to_string(int(theta)) +
                             (back ? "_back" : "_front"),
                         alpha, theta, back});
  return cases;
}

std::unique_ptr<Material> make_material(const Chi2Case& c) {
  // Coloured reflectance, so that the per-sample weight check covers Schlick per channel.
  if (c.alpha == 0) return std::make_unique<Diffuse>(Rgb(0.8f, 0.5f, 0.2f));
  return std::make_unique<RoughConductor>(Rgb(0.9f, 0.6f, 0.3f), c.alpha);
}

// Significance 0.01 for the whole family of chi-square tests (two grids per
// case), split by Sidak.
double chi2_case_alpha() { return sidak_alpha(0.01, 2 * int(chi2_cases().size())); }

class BsdfChi2 : public ::testing::TestWithParam<Chi2Case> {};

// One million samples: for the narrowest lobe (alpha = 0.05) the histogram then
// has 2000 to 6000 cells with expected counts >= 5, which resolves the lobe's
// shape; the power check below shows that this detects a pdf that belongs to
// a roughness 2% off. Each case takes ~0.8 s on one core.
constexpr int kChi2Samples = 1000000;

TEST_P(BsdfChi2, SamplingMatchesPdf) {
  const Chi2Case& c = GetParam();
  const auto material = make_material(c);
  const Vec3 wo = spherical(c.theta_deg * kPiD / 180, 1.0, c.back);
  const Chi2Report r = run_chi2(*material, wo, kChi2Samples, name_seed(c.name));
  const double alpha = chi2_case_alpha();
  std::printf(
      "chi2 %-17s fine: chi2 = %7.1f dof = %5d p = %.4f | coarse: chi2 = %6.1f dof = %3d p = %.4f | reject below "
      "%.2e | int pdf = %.6f, declined %.5f (expected %.5f) | albedo: int %.5f, MC %.5f +- %.5f | max rel err: "
      "weight %.1e, pdf %.1e | integration err <= %.3f sigma/cell, %.1e total\n",
      c.name.c_str(), r.chi2.statistic, r.chi2.dof, r.chi2.p_value, r.chi2_coarse.statistic, r.chi2_coarse.dof,
      r.chi2_coarse.p_value, alpha, r.pdf_integral, r.declined, r.declined_expected, r.albedo, r.mc_albedo, r.mc_se,
      r.worst_weight, r.worst_pdf, r.integration_sigma, r.integration_total);
  RecordProperty("chi2", std::to_string(r.chi2.statistic));
  RecordProperty("dof", r.chi2.dof);
  RecordProperty("p_value", std::to_string(r.chi2.p_value));
  RecordProperty("p_value_coarse", std::to_string(r.chi2_coarse.p_value));
  RecordProperty("pdf_integral", std::to_string(r.pdf_integral));

  EXPECT_EQ(r.chi2.stray, 0) << "samples where pdf() integrates to exactly 0";
  EXPECT_GT(r.chi2.p_value, alpha) << "chi2 = " << r.chi2.statistic << " with " << r.chi2.dof << " dof";
  EXPECT_GT(r.chi2_coarse.p_value, alpha) << "chi2 = " << r.chi2_coarse.statistic << " with " << r.chi2_coarse.dof
                                          << " dof";
  EXPECT_LT(r.integration_sigma, 0.1);
  EXPECT_EQ(r.unresolved, 0);
  EXPECT_EQ(r.wrong_side, 0);
  EXPECT_EQ(r.non_finite, 0);
  // Directions are unit vectors to float precision (1e-6 ~ 8 ulp).
  EXPECT_LT(r.worst_len, 1e-6);
  // pdf() and sample() compute the density from the same float expressions, so
  // they agree to rounding: 1e-5 relative (~80 ulp).
  EXPECT_LT(r.worst_pdf, 1e-5);
  // weight vs f cos / pdf: sample() evaluates Fresnel at the sampled normal,
  // eval() at the half vector recomputed from wi, which differ by rounding
  // only; 1e-4 relative leaves room for cancellation at grazing angles.
  EXPECT_LT(r.worst_weight, 1e-4);
  // The pdf integrates to at most 1 (the declined mass is what is missing);
  // 1e-5: the integration tolerance summed over the cells is below 1e-5.
  EXPECT_LE(r.pdf_integral, 1 + 1e-5);
  if (c.alpha == 0) {
    EXPECT_NEAR(r.pdf_integral, 1, 1e-5);
  }
  // Two estimates of the albedo: the integral of eval and the mean weight.
  // 5 standard errors plus the integration error bound.
  EXPECT_NEAR(r.mc_albedo, r.albedo, 5 * r.mc_se + r.albedo_error + 1e-6);
}

INSTANTIATE_TEST_SUITE_P(AllNonDeltaMaterials, BsdfChi2, ::testing::ValuesIn(chi2_cases()),
                         [](const ::testing::TestParamInfo<Chi2Case>& info) { return info.param.name; });

// Power: the same test must reject sampling that does not match its pdf. Here
// the samples come from GGX with alpha = 0.2 and the pdf from alpha = 0.204.
class SampleOneEvalAnother final : public Material {
 public:
  SampleOneEvalAnother(float sample_alpha, float pdf_alpha) : s_(Rgb(1), sample_alpha), p_(Rgb(1), pdf_alpha) {}
  std::string_view kind() const override { return "test"; }
  bool is_specular() const override { return false; }
  Rgb eval(Vec3 wo, Vec3 wi) const override { return p_.eval(wo, wi); }
  float pdf(Vec3 wo, Vec3 wi) const override { return p_.pdf(wo, wi); }
  std::optional<BsdfSample> sample(Vec3 wo, float u_lobe, Vec2f u) const override { return s_.sample(wo, u_lobe, u); }

 private:
  RoughConductor s_, p_;
};

TEST(Chi2Machinery, RejectsAPdfTwoPercentOff) {
  const double alpha = chi2_case_alpha();
  double p_min[3];
  int i = 0;
  for (const float wrong_alpha : {0.202f, 0.204f, 0.21f}) {
    const SampleOneEvalAnother wrong(0.2f, wrong_alpha);
    const Chi2Report r = run_chi2(wrong, spherical(30 * kPiD / 180, 1.0, false), kChi2Samples, 5);
    std::printf("power: GGX samples at alpha 0.2 against the pdf at alpha %.3f: fine chi2 = %.0f dof = %d p = %.3g; coarse chi2 = %.0f dof = %d p = %.3g\n",
                wrong_alpha, r.chi2.statistic, r.chi2.dof, r.chi2.p_value, r.chi2_coarse.statistic, r.chi2_coarse.dof,
                r.chi2_coarse.p_value);
    p_min[i++] = std::min(r.chi2.p_value, r.chi2_coarse.p_value);
  }
  // A roughness 2% off must be rejected at the per-test significance used for
  // the real cases (1% off is reported only: it is near the limit of 1e6 samples).
  EXPECT_LT(p_min[1], alpha);
  EXPECT_LT(p_min[2], alpha);
}

// --- The chi-square machinery itself --------------------------------------------

TEST(Chi2Machinery, IncompleteGammaMatchesClosedForms) {
  // dof 2: p = exp(-x / 2). dof 1: p = erfc(sqrt(x / 2)). Even dof 2k:
  // Q(k, y) = exp(-y) sum_{j<k} y^j / j!, summed in logs for k up to 1000.
  double worst = 0;
  for (double x : {0.01, 0.5, 1.0, 3.0, 10.0, 40.0}) {
    worst = std::max(worst, rel_err(test::chi2_p_value(x, 2), std::exp(-x / 2)));
    worst = std::max(worst, rel_err(test::chi2_p_value(x, 1), std::erfc(std::sqrt(x / 2))));
  }
  for (int k : {1, 5, 50, 500, 1000}) {
    for (double ratio : {0.5, 0.9, 1.0, 1.1, 1.3}) {
      const double y = k * ratio;
      double log_sum = -INFINITY;
      for (int j = 0; j < k; ++j) {
        const double t = j * std::log(y) - std::lgamma(j + 1.0);
        log_sum = std::max(log_sum, t) + std::log1p(std::exp(-std::fabs(log_sum - t)));
      }
      const double exact = std::exp(-y + log_sum);
      if (exact > 1e-200) worst = std::max(worst, rel_err(test::regularized_gamma_q(k, y), exact));
    }
  }
  std::printf("incomplete gamma: max relative error against closed forms = %.2e\n", worst);
  EXPECT_LT(worst, 1e-9);
}

TEST(Chi2Machinery, PoolsSparseCellsAndFlagsStraySamples) {
  // Exact agreement gives chi2 = 0 and p = 1; cells below 5 are pooled.
  const std::vector<double> e = {100, 100, 1, 1, 1, 2}, o = {100, 100, 1, 1, 1, 2};
  const auto r = pearson_chi2(o, e);
  EXPECT_EQ(r.cells_tested, 2);
  EXPECT_EQ(r.cells_pooled, 4);
  EXPECT_EQ(r.dof, 2);
  EXPECT_NEAR(r.p_value, 1, 1e-12);
  const auto stray = pearson_chi2({100, 100, 3}, {103, 100, 0});
  EXPECT_EQ(stray.stray, 3);
  EXPECT_EQ(stray.p_value, 0);
  std::printf("pooling: exact counts give chi2 = %.1f, dof = %d (2 cells + 1 pooled of 4), p = %.3f; 3 stray samples give p = %.0f\n",
              r.statistic, r.dof, r.p_value, stray.p_value);
}

// --- Microfacet distribution and masking ------------------------------------------

TEST(RoughConductor, DistributionAndMaskingAreNormalised) {
  // Projected area: integral of D(m) cos theta_m over the hemisphere = 1.
  // Smith: integral of G1(wo) max(0, wo.m) D(m) / cos theta_o = 1 (the visible
  // normal distribution is a density); this holds exactly for GGX's Lambda.
  // Adaptive integration to 1e-9 per cell of 1600, or 1e-5 of the cell's value
  // (D carries up to 6e-5 relative float error at alpha = 0.05: see
  // DistributionIsAccurateAtSmallRoughness); tolerance 1e-5 covers both.
  const Grid& g = integration_grid();
  for (const float alpha : {0.05f, 0.2f, 0.7f, 1.0f}) {
    const RoughConductor rc(Rgb(1), alpha);
    const double proj = g.integrate_total([&](Vec3 m) { return rc.distribution(m) * std::max(0.0f, m.z); }, 1e-9, 1e-5);
    EXPECT_NEAR(proj, 1, 1e-5) << "alpha " << alpha;
    std::printf("alpha %.2f: int D cos = %.7f; int D_wo over visible normals:", alpha, proj);
    for (const float theta : {0.0f, 45.0f, 80.0f, 89.0f}) {
      const Vec3 wo = spherical(theta * kPiD / 180, 0.3, false);
      const float g1 = 1 / (1 + rc.lambda(wo));
      const double vis = g.integrate_total(
          [&](Vec3 m) { return g1 * std::max(0.0f, dot(wo, m)) * rc.distribution(m) / wo.z; }, 1e-9, 1e-5);
      std::printf(" %.0f deg %.7f", theta, vis);
      EXPECT_NEAR(vis, 1, 1e-5) << "alpha " << alpha << " theta " << theta;
    }
    std::printf("\n");
  }
}

// Integral over the hemisphere of f(theta) for a function with rotational
// symmetry about z, as 2 pi * integral of f sin theta dtheta, with theta =
// (pi / 2) s^4 so that nodes crowd at the pole where lobes of width alpha =
// 0.001 live: 4000 segments of s with 24-point Gauss-Legendre each.
template <class F>
double integrate_about_pole(F&& f) {
  static const GaussLegendre rule(24);
  const int segments = 4000;
  double sum = 0;
  for (int i = 0; i < segments; ++i) {
    const double s0 = double(i) / segments, s1 = double(i + 1) / segments;
    for (size_t k = 0; k < rule.x.size(); ++k) {
      const double s = 0.5 * (s0 + s1) + 0.5 * (s1 - s0) * rule.x[k], w = 0.5 * (s1 - s0) * rule.w[k];
      const double theta = 0.5 * kPiD * s * s * s * s, dtheta = 2 * kPiD * s * s * s;
      sum += w * dtheta * std::sin(theta) * f(theta);
    }
  }
  return 2 * kPiD * sum;
}

// GGX D(m) = alpha^2 / (pi (cos^2 (alpha^2 - 1) + 1)^2) evaluated in double from
// the float vector it is given (normalised in double), in the cancellation-free
// form alpha^2 / (pi (alpha^2 z^2 + x^2 + y^2)^2).
double reference_ggx(Vec3 m, double alpha) {
  const double x = m.x, y = m.y, z = m.z, n2 = x * x + y * y + z * z, a2 = alpha * alpha;
  const double d = (a2 * z * z + x * x + y * y) / n2;
  return z > 0 ? a2 / (kPiD * d * d) : 0;
}

TEST(RoughConductor, DistributionIsAccurateAtSmallRoughness) {
  // The parameter table allows alpha down to 0.001. Pointwise: D(m) at 500
  // angles in [0, 5 alpha] against the double reference; a float evaluation
  // free of cancellation is good to ~1e-6 relative (a dozen roundings), so
  // tolerance 1e-4. Normalisation: integral of D cos theta = 1, tolerance 1e-4
  // (the same rule gives 1 to 1e-9 for the double reference), and so the pdf
  // at normal incidence must integrate to <= 1 + 1e-4.
  for (const float alpha : {0.001f, 0.002f, 0.005f, 0.01f, 0.02f, 0.05f, 0.2f}) {
    const RoughConductor rc(Rgb(1), alpha);
    double worst = 0, worst_theta = 0;
    for (int k = 0; k <= 500; ++k) {
      const double theta = 5.0 * alpha * k / 500;
      for (const double phi : {0.0, 0.7, 2.5}) {
        const Vec3 m = spherical(theta, phi, false);
        const double e = rel_err(rc.distribution(m), reference_ggx(m, alpha));
        if (e > worst) worst = e, worst_theta = theta;
      }
    }
    const auto on_meridian = [](double theta) { return spherical(theta, 0.7, false); };
    const double norm = integrate_about_pole([&](double t) { return rc.distribution(on_meridian(t)) * std::cos(t); });
    const double norm_ref = integrate_about_pole([&](double t) { return reference_ggx(on_meridian(t), alpha) * std::cos(t); });
    // pdf(wo = normal, wi) over wi: the lobe is symmetric about the normal.
    const double pdf_int = integrate_about_pole([&](double t) { return rc.pdf({0, 0, 1}, on_meridian(t)); });
    std::printf("alpha %.3f: max rel err of D = %.2e (at theta = %.2f alpha); int D cos = %.6f (double reference %.9f); int pdf(normal) = %.6f\n",
                alpha, worst, worst_theta / alpha, norm, norm_ref, pdf_int);
    RecordProperty("D_rel_err_alpha_" + std::to_string(alpha), std::to_string(worst));
    EXPECT_NEAR(norm_ref, 1, 1e-8);
    EXPECT_LT(worst, 1e-4) << "alpha " << alpha;
    EXPECT_NEAR(norm, 1, 1e-4) << "alpha " << alpha;
    EXPECT_LE(pdf_int, 1 + 1e-4) << "alpha " << alpha;
  }
}

TEST(RoughConductor, WhiteFurnaceAlbedoAtMostOne) {
  // Reflectance 1 makes Schlick's F = 1, so the albedo is the fraction of energy
  // the single-scattering GGX lobe keeps: at most 1 at every angle, and less
  // for rough cases (multiple scattering is not modelled). Two estimates: the
  // integral of eval * |cos| (adaptive, 1e-8 per cell of 1600 or 1e-4 of its
  // value: eval's own float noise is up to 6e-5 relative at alpha = 0.05, see
  // DistributionIsAccurateAtSmallRoughness, and no rule can resolve below
  // that; the error bound is added to the tolerances) and the mean of 1e5 sample weights (each must itself be <= 1:
  // weight = G2 / G1 with F = 1); they must agree within 5 standard errors
  // plus the integration error bound.
  const Grid& g = integration_grid();
  const int n = 100000;
  for (const float alpha : {0.05f, 0.2f, 0.7f, 1.0f}) {
    const RoughConductor rc(Rgb(1), alpha);
    std::printf("furnace alpha %.2f:", alpha);
    for (const float theta : {0.0f, 30.0f, 60.0f, 75.0f, 85.0f, 89.0f}) {
      for (const bool back : {false, true}) {
        const Vec3 wo = spherical(theta * kPiD / 180, 2.0, back);
        double err = 0;
        int unresolved = 0;
        const double albedo =
            g.integrate_total([&](Vec3 wi) { return rc.eval(wo, wi).g * std::fabs(wi.z); }, 1e-8, 1e-4, &err,
                              &unresolved);
        Rng rng(17 + back);
        double sum = 0, sum2 = 0, max_w = 0;
        for (int k = 0; k < n; ++k)
          if (const auto s = rc.sample(wo, rng.next(), rng.next_2d())) {
            sum += s->weight.g;
            sum2 += double(s->weight.g) * s->weight.g;
            max_w = std::max(max_w, double(s->weight.max()));
          }
        const double mc = sum / n, se = std::sqrt(std::max(0.0, sum2 / n - mc * mc) / n);
        if (!back) std::printf(" %2.0f deg %.4f (MC %.4f)", theta, albedo, mc);
        const std::string where = "alpha " + std::to_string(alpha) + " theta " + std::to_string(theta) +
                                  (back ? " back" : " front");
        EXPECT_EQ(unresolved, 0) << where;
        EXPECT_LE(albedo, 1 + err + 1e-6) << where;
        EXPECT_LE(mc, 1.0) << where;
        EXPECT_LE(max_w, 1 + 1e-6) << where;  // G2 / G1 <= 1, plus float rounding
        EXPECT_NEAR(mc, albedo, 5 * se + err + 1e-6) << where;
      }
    }
    std::printf("\n");
  }
}

TEST(Bsdf, EvalIsReciprocal) {
  // eval(wo, wi) == eval(wi, wo) for random pairs on either side; zero across sides.
  Rng rng(23);
  std::vector<std::unique_ptr<Material>> materials;
  materials.push_back(std::make_unique<Diffuse>(Rgb(0.8f, 0.5f, 0.2f)));
  for (const float alpha : {0.05f, 0.2f, 0.7f, 1.0f})
    materials.push_back(std::make_unique<RoughConductor>(Rgb(0.9f, 0.6f, 0.3f), alpha));
  double worst = 0;
  for (const auto& m : materials) {
    for (int k = 0; k < 100000; ++k) {
      const bool back = k & 1;
      // Uniform directions in the hemisphere, cos theta down to 1e-3.
      const auto dir = [&] {
        const double z = 1e-3 + (1 - 1e-3) * rng.next(), phi = 2 * kPiD * rng.next();
        return spherical(std::acos(z), phi, back);
      };
      const Vec3 a = dir(), b = dir();
      const Rgb f_ab = m->eval(a, b), f_ba = m->eval(b, a);
      // Relative 1e-4 in the value, or an absolute 1e-6 of the largest channel
      // where the GGX peak of height ~1e4 makes tiny values irrelevant.
      for (int ch = 0; ch < 3; ++ch) {
        const double e = rel_err(f_ab[ch], f_ba[ch]);
        worst = std::max(worst, e);
        EXPECT_LT(e, 1e-4) << m->kind() << " " << f_ab[ch] << " vs " << f_ba[ch];
      }
      const Vec3 c{b.x, b.y, -b.z};
      EXPECT_TRUE(m->eval(a, c).is_black());
      EXPECT_EQ(m->pdf(a, c), 0.0f);
    }
  }
  std::printf("reciprocity: max relative |f(wo, wi) - f(wi, wo)| = %.2e over 5 materials x 1e5 pairs\n", worst);
}

// --- Delta materials ----------------------------------------------------------------

// Double-precision Fresnel in the cosine form (fresnel_reference.h;
// test_fresnel.cpp checks the float code against an independent angle-form
// reference; here the cosine form is enough to check that the material passes
// the right indices and cosine).
double reference_fresnel(double cos_i, double n1, double n2) {
  return fresnel_from_cos_t2(cos_i, n1, n2, 1 - (n1 / n2) * (n1 / n2) * (1 - cos_i * cos_i));
}
TEST(Conductor, MirrorsExactlyWithSchlickWeight) {
  const Rgb r0(0.95f, 0.6f, 0.1f);
  const Conductor mirror(r0);
  double worst = 0;
  for (const float theta : {0.0f, 20.0f, 45.0f, 70.0f, 85.0f, 89.9f})
    for (const bool back : {false, true}) {
      const Vec3 wo = spherical(theta * kPiD / 180, 0.7, back);
      SpecularBranch b[2];
      ASSERT_EQ(mirror.specular_branches(wo, b), 1);
      EXPECT_EQ(b[0].wi.x, -wo.x);
      EXPECT_EQ(b[0].wi.y, -wo.y);
      EXPECT_EQ(b[0].wi.z, wo.z);
      EXPECT_EQ(b[0].fresnel_share, 1.0f);
      EXPECT_EQ(b[0].lobe, kReflection | kSpecular);
      const double m = 1 - std::fabs(double(wo.z));
      for (int ch = 0; ch < 3; ++ch) {
        const double schlick = r0[ch] + (1 - r0[ch]) * m * m * m * m * m;
        worst = std::max(worst, std::fabs(b[0].weight[ch] - schlick));
        EXPECT_NEAR(b[0].weight[ch], schlick, 1e-6);  // float rounding of a value <= 1
      }
      const auto s = mirror.sample(wo, 0.3f, {0.1f, 0.9f});
      ASSERT_TRUE(s);
      EXPECT_TRUE(s->is_delta());
      EXPECT_EQ(s->pdf, 1.0f);
      EXPECT_EQ(s->eta_ratio, 1.0f);
      EXPECT_EQ(s->wi.z, wo.z);
      EXPECT_EQ(s->weight.r, b[0].weight.r);
      EXPECT_TRUE(mirror.eval(wo, s->wi).is_black());
      EXPECT_EQ(mirror.pdf(wo, s->wi), 0.0f);
    }
  std::printf("mirror: max |weight - Schlick| = %.2e\n", worst);
  SpecularBranch b[2];
  EXPECT_EQ(mirror.specular_branches({1, 0, 0}, b), 0);
}

struct Interface {
  float interior, exterior;
};

TEST(Dielectric, BranchesCarryFresnelSharesSnellAndEtaRatio) {
  double worst_f = 0, worst_snell = 0, worst_sum = 0;
  for (const Interface io : {Interface{1.5f, 1}, Interface{1.33f, 1}, Interface{1, 1.33f}, Interface{10, 1},
                             Interface{1.0001f, 1}}) {
    const Dielectric d(io.interior, io.exterior);
    for (int k = 0; k <= 200; ++k) {
      const double theta = (k / 200.0) * 89.9 * kPiD / 180;
      for (const bool back : {false, true}) {
        const Vec3 wo = spherical(theta, 0.4, back);
        const double eta_o = back ? io.interior : io.exterior, eta_t = back ? io.exterior : io.interior;
        const double f_ref = reference_fresnel(std::fabs(wo.z), eta_o, eta_t);
        SpecularBranch b[2];
        const int n = d.specular_branches(wo, b);
        // Reflection first, exactly mirrored.
        EXPECT_EQ(b[0].wi.x, -wo.x);
        EXPECT_EQ(b[0].wi.z, wo.z);
        EXPECT_EQ(b[0].lobe, kReflection | kSpecular);
        EXPECT_EQ(b[0].eta_ratio, 1.0f);
        if (f_ref >= 1 || n == 1) {
          // Total internal reflection: one branch with share and weight 1. The
          // reference and the float code may disagree within rounding of the
          // critical angle only.
          EXPECT_EQ(n, 1);
          EXPECT_GT(f_ref, 0.99) << "TIR declared far from the critical angle";
          EXPECT_EQ(b[0].fresnel_share, 1.0f);
          EXPECT_EQ(b[0].weight.g, 1.0f);
          continue;
        }
        ASSERT_EQ(n, 2);
        // Shares sum to 1 (one float rounding of 1 - F: 6e-8).
        worst_sum = std::max(worst_sum, std::fabs(double(b[0].fresnel_share) + b[1].fresnel_share - 1));
        EXPECT_NEAR(double(b[0].fresnel_share) + b[1].fresnel_share, 1, 1.2e-7);
        // Shares and weights are F and 1 - F: symmetric, no eta^2 (the integrator's).
        worst_f = std::max(worst_f, std::fabs(b[0].fresnel_share - f_ref));
        EXPECT_EQ(b[0].fresnel_share, fresnel_dielectric(std::fabs(wo.z), float(eta_o), float(eta_t)));
        EXPECT_NEAR(b[0].fresnel_share, f_ref, float_tolerance(std::fabs(wo.z), eta_o, eta_t));
        EXPECT_EQ(b[0].weight.g, b[0].fresnel_share);
        EXPECT_EQ(b[1].weight.g, b[1].fresnel_share);
        EXPECT_EQ(b[1].weight.r, b[1].weight.b);
        // Refraction: other side, Snell's law, unit length, azimuth turned by pi.
        const Vec3 t = b[1].wi;
        EXPECT_EQ(b[1].lobe, kTransmission | kSpecular);
        EXPECT_LT(t.z * wo.z, 0);
        EXPECT_NEAR(length(t), 1, 1e-5);
        const double sin_o = std::sqrt(double(wo.x) * wo.x + double(wo.y) * wo.y);
        const double sin_t = std::sqrt(double(t.x) * t.x + double(t.y) * t.y);
        worst_snell = std::max(worst_snell, std::fabs(eta_o * sin_o - eta_t * sin_t));
        EXPECT_NEAR(eta_o * sin_o, eta_t * sin_t, 1e-5 * eta_t);
        EXPECT_LE(t.x * wo.x + t.y * wo.y, 0);
        EXPECT_NEAR(t.x * wo.y - t.y * wo.x, 0, 1e-6);
        // eta_ratio = eta on wo's side / eta on wi's side.
        EXPECT_FLOAT_EQ(b[1].eta_ratio, float(eta_o / eta_t));
      }
    }
  }
  std::printf("dielectric branches: max |F - F_ref| = %.2e, max |share sum - 1| = %.2e, max |eta_o sin_o - eta_t sin_t| = %.2e\n",
              worst_f, worst_sum, worst_snell);
}

TEST(Dielectric, EtaRatioBothWaysAndTotalInternalReflection) {
  // Water surface: air in front (exterior 1), water behind (ior 1.33).
  const Dielectric water(1.33f, 1);
  const Vec3 from_air = spherical(0.5, 0, false), from_water = spherical(0.5, 0, true);
  SpecularBranch b[2];
  ASSERT_EQ(water.specular_branches(from_air, b), 2);
  std::printf("water: eta_ratio air->water %.6f (1/1.33 = %.6f)", b[1].eta_ratio, 1 / 1.33);
  EXPECT_FLOAT_EQ(b[1].eta_ratio, 1 / 1.33f);
  ASSERT_EQ(water.specular_branches(from_water, b), 2);
  std::printf(", water->air %.6f\n", b[1].eta_ratio);
  EXPECT_FLOAT_EQ(b[1].eta_ratio, 1.33f);
  // Past the critical angle asin(1 / 1.33) = 48.75 deg, from below: TIR.
  for (const double theta_deg : {48.8, 60.0, 80.0, 89.9}) {
    const Vec3 wo = spherical(theta_deg * kPiD / 180, 1.0, true);
    ASSERT_EQ(water.specular_branches(wo, b), 1) << theta_deg;
    EXPECT_EQ(b[0].fresnel_share, 1.0f);
    EXPECT_EQ(b[0].weight.g, 1.0f);
    EXPECT_EQ(b[0].wi.z, wo.z);
    const auto s = water.sample(wo, 0.999f, {0.5f, 0.5f});
    ASSERT_TRUE(s);
    EXPECT_EQ(s->lobe, kReflection | kSpecular);
    EXPECT_EQ(s->weight.g, 1.0f);
  }
  ASSERT_EQ(water.specular_branches(spherical(48.7 * kPiD / 180, 1.0, true), b), 2);
  // wo in the tangent plane: no branch.
  EXPECT_EQ(water.specular_branches({1, 0, 0}, b), 0);
  EXPECT_FALSE(water.sample({1, 0, 0}, 0.5f, {0.5f, 0.5f}));
}

TEST(Dielectric, SampleChoosesReflectionWithFrequencyF) {
  // Binomial test: k reflections in n = 2e5 draws has standard error
  // sqrt(F (1 - F) / n); accept within 5 standard errors (two-sided p = 6e-7,
  // so the 24 cases together fail by chance with probability ~1e-5).
  const int n = 200000;
  for (const Interface io : {Interface{1.5f, 1}, Interface{1.33f, 1}, Interface{10, 1}}) {
    const Dielectric d(io.interior, io.exterior);
    for (const double theta_deg : {0.0, 45.0, 70.0, 85.0})
      for (const bool back : {false, true}) {
        const Vec3 wo = spherical(theta_deg * kPiD / 180, 0.2, back);
        SpecularBranch b[2];
        if (d.specular_branches(wo, b) == 1) continue;  // TIR: nothing to choose
        const double f = b[0].fresnel_share;
        Rng rng(99);
        int reflections = 0;
        for (int k = 0; k < n; ++k) {
          const auto s = d.sample(wo, rng.next(), rng.next_2d());
          ASSERT_TRUE(s);
          const bool refl = s->lobe & kReflection;
          reflections += refl;
          // Weight over choice probability: F / F = (1 - F) / (1 - F) = 1.
          EXPECT_FLOAT_EQ(s->weight.g, 1.0f);
          EXPECT_EQ(s->pdf, refl ? b[0].fresnel_share : b[1].fresnel_share);
          EXPECT_EQ(s->eta_ratio, refl ? 1.0f : b[1].eta_ratio);
          EXPECT_EQ(s->wi.z, refl ? b[0].wi.z : b[1].wi.z);
        }
        const double freq = double(reflections) / n, se = std::sqrt(f * (1 - f) / n);
        std::printf("dielectric %.2f/%.2f %2.0f deg %s: reflected %.5f, F = %.5f, z = %+.2f\n", io.interior,
                    io.exterior, theta_deg, back ? "back " : "front", freq, f, (freq - f) / se);
        EXPECT_NEAR(freq, f, 5 * se + 1.0 / n);
      }
  }
}

TEST(Dielectric, IorExtremesAndGrazingStayFinite) {
  // 1 + 1e-4: refraction nearly straight through, reflection ~ 2.5e-9 at normal incidence.
  const Dielectric faint(1.0001f, 1);
  SpecularBranch b[2];
  double max_f = 0, max_bend = 0;
  for (const double theta_deg : {0.0, 30.0, 60.0, 80.0}) {
    const Vec3 wo = spherical(theta_deg * kPiD / 180, 0.5, false);
    ASSERT_EQ(faint.specular_branches(wo, b), 2);
    EXPECT_LT(b[0].fresnel_share, 1e-5);
    // Bends by (1 - 1 / 1.0001) tan(theta) ~ 1e-4 tan(theta) radians; 20% margin plus rounding.
    const double bend = length(b[1].wi + wo);
    EXPECT_LT(bend, 1.2e-4 * std::tan(theta_deg * kPiD / 180) + 1e-6);
    max_f = std::max(max_f, double(b[0].fresnel_share));
    max_bend = std::max(max_bend, bend);
  }
  std::printf("IOR 1.0001, 0..80 deg: max F = %.2e, max |wt + wo| = %.2e\n", max_f, max_bend);
  // IOR 10 and grazing incidence (cos 1e-7): every value finite.
  for (const Interface io : {Interface{10, 1}, Interface{1.0001f, 1}, Interface{1.5f, 1}}) {
    const Dielectric d(io.interior, io.exterior);
    for (const bool back : {false, true}) {
      const float z = back ? -1e-7f : 1e-7f;
      const Vec3 wo{std::sqrt(1 - 1e-14f), 0, z};
      const int n = d.specular_branches(wo, b);
      ASSERT_GE(n, 1);
      for (int i = 0; i < n; ++i) {
        EXPECT_TRUE(is_finite(b[i].wi));
        EXPECT_TRUE(b[i].weight.is_finite());
        EXPECT_TRUE(std::isfinite(b[i].eta_ratio));
      }
      EXPECT_GT(b[0].fresnel_share, 0.999f);
      const auto s = d.sample(wo, 0.9999999f, {0, 0});
      ASSERT_TRUE(s);
      EXPECT_TRUE(s->weight.is_finite());
      EXPECT_GT(s->pdf, 0);
      std::printf("grazing cos 1e-7, %.4f/%.0f %s: %d branch(es), F = %.7f, sampled weight %.3f pdf %.3g\n",
                  io.interior, io.exterior, back ? "back " : "front", n, b[0].fresnel_share, s->weight.g, s->pdf);
    }
  }
}

}  // namespace
}  // namespace snell
