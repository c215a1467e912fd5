// Statistics for the sampling tests, header-only so the test CMake (which globs
// test_*.cpp) needs nothing more: the regularised incomplete gamma function,
// Pearson's chi-square test with pooling of sparse cells (as in Mitsuba 3's
// chi2 test), the Sidak correction, Gauss-Legendre quadrature for integrating
// a pdf over histogram cells, and the Kolmogorov-Smirnov statistic.
//
// Nothing here depends on the renderer: it is plain double-precision maths.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <string>
#include <vector>

namespace snell::test {

// --- Regularised incomplete gamma (Numerical Recipes, 3rd ed., §6.2) ----------

// P(a, x) by its power series; converges quickly for x < a + 1.
inline double gamma_p_series(double a, double x) {
  if (x <= 0) return 0;
  double ap = a, term = 1.0 / a, sum = term;
  for (int n = 0; n < 100000; ++n) {
    ap += 1;
    term *= x / ap;
    sum += term;
    if (std::fabs(term) < std::fabs(sum) * 1e-16) break;
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

// Q(a, x) by its continued fraction (modified Lentz); converges for x > a + 1.
inline double gamma_q_continued_fraction(double a, double x) {
  constexpr double kTiny = 1e-300;
  double b = x + 1 - a, c = 1 / kTiny, d = 1 / b, h = d;
  for (int i = 1; i < 100000; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1 / d;
    const double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1) < 1e-16) break;
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

// Q(a, x) = Gamma(a, x) / Gamma(a), the upper regularised incomplete gamma.
inline double regularized_gamma_q(double a, double x) {
  if (x <= 0) return 1;
  return x < a + 1 ? 1 - gamma_p_series(a, x) : gamma_q_continued_fraction(a, x);
}

// P(X >= statistic) for X ~ chi-square with dof degrees of freedom.
inline double chi2_p_value(double statistic, double dof) { return regularized_gamma_q(0.5 * dof, 0.5 * statistic); }

// Per-test significance that keeps the family-wise rate at alpha over n tests.
inline double sidak_alpha(double alpha, int n) { return 1 - std::pow(1 - alpha, 1.0 / n); }

// --- Pearson chi-square with pooling -------------------------------------------

struct Chi2Result {
  double statistic = 0;
  int dof = 0;
  double p_value = 1;
  int cells_tested = 0;   // cells that entered the statistic on their own
  int cells_pooled = 0;   // sparse cells merged into one pooled cell
  double stray = 0;       // samples in cells whose expected count is exactly 0
};

// Cells are sorted by expected count; those below min_expected are pooled into
// one cell (and further cells join it until it reaches min_expected), so every
// term of the statistic has an expected count of at least min_expected, where
// the chi-square approximation to Pearson's statistic holds. Samples in a cell
// whose expected count is exactly zero cannot be explained by any fluctuation:
// they are counted in `stray` and force p = 0.
inline Chi2Result pearson_chi2(const std::vector<double>& observed, const std::vector<double>& expected,
                               double min_expected = 5) {
  Chi2Result r;
  std::vector<size_t> order(expected.size());
  std::iota(order.begin(), order.end(), size_t{0});
  std::sort(order.begin(), order.end(), [&](size_t a, size_t b) { return expected[a] < expected[b]; });
  double pooled_obs = 0, pooled_exp = 0;
  for (size_t i : order) {
    const double o = observed[i], e = expected[i];
    if (e == 0) {
      r.stray += o;
    } else if (e < min_expected || (r.cells_pooled > 0 && pooled_exp < min_expected)) {
      pooled_obs += o;
      pooled_exp += e;
      ++r.cells_pooled;
    } else {
      r.statistic += (o - e) * (o - e) / e;
      ++r.dof;
      ++r.cells_tested;
    }
  }
  if (pooled_exp > 0) {
    r.statistic += (pooled_obs - pooled_exp) * (pooled_obs - pooled_exp) / pooled_exp;
    ++r.dof;
  }
  r.dof -= 1;  // the counts are constrained to sum to the number of samples
  r.p_value = (r.stray > 0 || r.dof < 1) ? 0.0 : chi2_p_value(r.statistic, r.dof);
  return r;
}

// --- Gauss-Legendre quadrature --------------------------------------------------

// Nodes and weights on [-1, 1], by Newton's method on the Legendre polynomial
// (Numerical Recipes gauleg). An n-point rule is exact for degree 2n - 1.
struct GaussLegendre {
  std::vector<double> x, w;
  explicit GaussLegendre(int n) : x(n), w(n) {
    const double pi = 3.14159265358979323846;
    for (int i = 0; i < (n + 1) / 2; ++i) {
      double z = std::cos(pi * (i + 0.75) / (n + 0.5)), pp = 0;
      for (int it = 0; it < 100; ++it) {
        double p1 = 1, p2 = 0;
        for (int j = 1; j <= n; ++j) {
          const double p3 = p2;
          p2 = p1;
          p1 = ((2.0 * j - 1) * z * p2 - (j - 1.0) * p3) / j;
        }
        pp = n * (z * p1 - p2) / (z * z - 1);
        const double z1 = z;
        z = z1 - p1 / pp;
        if (std::fabs(z - z1) < 1e-15) break;
      }
      x[i] = -z;
      x[n - 1 - i] = z;
      w[i] = w[n - 1 - i] = 2 / ((1 - z * z) * pp * pp);
    }
  }
  // Integral of f over [a, b] x [c, d] with the tensor-product rule.
  template <class F>
  double integrate(F&& f, double a, double b, double c, double d) const {
    const double hx = 0.5 * (b - a), mx = 0.5 * (a + b), hy = 0.5 * (d - c), my = 0.5 * (c + d);
    double sum = 0;
    for (size_t i = 0; i < x.size(); ++i)
      for (size_t j = 0; j < x.size(); ++j) sum += w[i] * w[j] * f(mx + hx * x[i], my + hy * x[j]);
    return sum * hx * hy;
  }
};

// Adaptive integration over a rectangle: the 12-point rule, checked against the
// 6-point rule. Where they differ by more than tol the rectangle is split 2 x 2
// (each child with tol / 2), down to `depth` levels. Accumulates into `out`
// the value (12-point rule at the leaves) and, as its error bound, the sum of
// the leaves' |12-point - 6-point| differences: that bounds the error of the
// 6-point rule, and for integrands smooth on the scale of a leaf the 12-point
// rule is better by orders of magnitude. Integrands evaluated in float carry
// ~1e-7 relative rounding in every value, so the two rules cannot agree better
// than that: a difference below rel_floor * |value| (default 1e-6) also counts
// as converged.
struct AdaptiveIntegral {
  double value = 0;
  double error = 0;
  int unresolved = 0;  // leaves that hit the depth limit above tolerance
};
template <class F>
void adaptive_integrate(const F& f, double a, double b, double c, double d, double tol, int depth,
                        AdaptiveIntegral& out, double rel_floor = 1e-6) {
  static const GaussLegendre lo(6), hi(12);
  const double fine = hi.integrate(f, a, b, c, d), coarse = lo.integrate(f, a, b, c, d);
  const double diff = std::fabs(fine - coarse);
  const bool converged = diff <= std::max(tol, rel_floor * std::fabs(fine));
  if (converged || depth == 0) {
    out.value += fine;
    out.error += diff;
    if (!converged) ++out.unresolved;
    return;
  }
  const double mx = 0.5 * (a + b), my = 0.5 * (c + d);
  adaptive_integrate(f, a, mx, c, my, tol / 2, depth - 1, out, rel_floor);
  adaptive_integrate(f, mx, b, c, my, tol / 2, depth - 1, out, rel_floor);
  adaptive_integrate(f, a, mx, my, d, tol / 2, depth - 1, out, rel_floor);
  adaptive_integrate(f, mx, b, my, d, tol / 2, depth - 1, out, rel_floor);
}

// --- Kolmogorov-Smirnov against U[0, 1) -------------------------------------------

// D_n = sup |F_n(x) - x| for the empirical cdf F_n of the values.
inline double ks_statistic_uniform(std::vector<double> values) {
  std::sort(values.begin(), values.end());
  const double n = double(values.size());
  double d = 0;
  for (size_t i = 0; i < values.size(); ++i)
    d = std::max({d, (i + 1) / n - values[i], values[i] - i / n});
  return d;
}

// Asymptotic critical value of sqrt(n) D_n at significance alpha:
// P(K > k) ~= 2 exp(-2 k^2) (Kolmogorov's limit, first term; accurate to well
// under 1% for alpha <= 0.05), so k = sqrt(-ln(alpha / 2) / 2); 1.628 at 0.01.
inline double ks_critical_value(double alpha, size_t n) {
  return std::sqrt(-0.5 * std::log(0.5 * alpha)) / std::sqrt(double(n));
}

}  // namespace snell::test
