// The padded, shuffled, Owen-scrambled Sobol sampler (Burley 2020) and the
// warps built on it: range, determinism, (0,2)-net stratification of every
// 2D projection, decorrelation of dimensions and of neighbouring pixels,
// at_index, and Kolmogorov-Smirnov uniformity.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <vector>

#include "chi2.h"
#include "core/sampler.h"
#include "core/sampling.h"

namespace snell {
namespace {

using test::ks_critical_value;
using test::ks_statistic_uniform;

constexpr uint64_t kSeeds[] = {0, 1, 0xdeadbeefcafeull};
constexpr uint64_t kKeys[] = {0, 1, 640 * 359 + 17, uint64_t(1) << 40};

// The sample at (seed, stream, key, index) after skipping to dimension dim.
Vec2f sample_2d(uint64_t seed, uint64_t key, uint64_t index, uint32_t dim, Stream stream = Stream::Test) {
  Sampler s(seed, stream, key, index);
  s.set_dimension(dim);
  return s.next_2d();
}
float sample_1d(uint64_t seed, uint64_t key, uint64_t index, uint32_t dim, Stream stream = Stream::Test) {
  Sampler s(seed, stream, key, index);
  s.set_dimension(dim);
  return s.next_1d();
}

TEST(Sampler, ValuesAreInUnitInterval) {
  // Every value in [0, 1), on a 2^-24 lattice (24 bits fill a float mantissa),
  // including indices past 2^32, whose high bits go into the scramble.
  uint64_t count = 0;
  float lo = 1, hi = 0;
  for (const uint64_t seed : kSeeds)
    for (const uint64_t key : kKeys)
      for (const uint64_t index : {uint64_t(0), uint64_t(1), uint64_t(12345), (uint64_t(1) << 32) + 5, ~uint64_t(0)})
        for (const Stream stream : {Stream::Camera, Stream::Photon, Stream::Test}) {
          Sampler s(seed, stream, key, index);
          for (int d = 0; d < 64; ++d) {
            const float v = (d % 3 == 0) ? s.next_1d() : s.next_2d().y;
            ASSERT_GE(v, 0.0f);
            ASSERT_LT(v, 1.0f);
            ASSERT_EQ(v * 0x1p24f, std::floor(v * 0x1p24f));
            lo = std::min(lo, v), hi = std::max(hi, v);
            ++count;
          }
        }
  for (uint32_t i = 0; i < (1u << 16); ++i) {
    const Vec2f u = sample_2d(1, 2, i, 0);
    ASSERT_LT(u.x, 1.0f);
    ASSERT_LT(u.y, 1.0f);
  }
  std::printf("range: %llu values + 2^17 more, all in [0, 1); min %.3g, max %.8f\n", (unsigned long long)count, lo,
              hi);
}

std::vector<float> sequence(uint64_t seed, Stream stream, uint64_t key, uint64_t index, int n) {
  Sampler s(seed, stream, key, index);
  std::vector<float> out;
  for (int k = 0; k < n; ++k) {
    if (k % 3 == 2) {
      out.push_back(s.next_1d());
    } else {
      const Vec2f u = s.next_2d();
      out.push_back(u.x);
      out.push_back(u.y);
    }
  }
  return out;
}
// Fraction of positions where two sequences agree exactly.
double agreement(const std::vector<float>& a, const std::vector<float>& b) {
  int same = 0;
  for (size_t i = 0; i < a.size(); ++i) same += a[i] == b[i];
  return double(same) / a.size();
}

TEST(Sampler, DeterministicAndDistinct) {
  const auto base = sequence(7, Stream::Camera, 1234, 99, 60);
  // Same arguments: the same numbers, in a fresh object and in a copy mid-way.
  EXPECT_EQ(base, sequence(7, Stream::Camera, 1234, 99, 60));
  Sampler a(7, Stream::Camera, 1234, 99);
  a.next_2d();
  Sampler b = a;
  EXPECT_EQ(a.next_1d(), b.next_1d());
  // A different seed, stream, key or index changes the numbers: two values
  // on a 2^-24 lattice agree by chance with probability 6e-8, so in 100 values
  // not once (allow 1).
  const double changes[] = {agreement(base, sequence(8, Stream::Camera, 1234, 99, 60)),
                            agreement(base, sequence(7, Stream::Photon, 1234, 99, 60)),
                            agreement(base, sequence(7, Stream::Camera, 1235, 99, 60)),
                            agreement(base, sequence(7, Stream::Camera, 1234, 100, 60)),
                            agreement(base, sequence(7, Stream::Camera, 1234, 99 + (uint64_t(1) << 32), 60))};
  for (const double c : changes) EXPECT_LE(c, 0.011);
  // Different dimensions of one sample differ from each other.
  std::set<float> distinct(base.begin(), base.end());
  EXPECT_GE(distinct.size(), base.size() - 1);
  std::printf("determinism: identical on repeat; agreement with seed/stream/key/index/high-index changed: %.3f %.3f %.3f %.3f %.3f; %zu of %zu values within one sample distinct\n",
              changes[0], changes[1], changes[2], changes[3], changes[4], distinct.size(), base.size());
}

// Every elementary interval of shape 2^a x 2^(k-a) holds exactly one of the
// 2^k points: the (0, k, 2)-net property of the Sobol (0, 2)-sequence, which
// Owen scrambling and the shuffle of an aligned block of indices preserve.
int net_violations(const std::vector<Vec2f>& pts, int k) {
  int bad = 0;
  for (int a = 0; a <= k; ++a) {
    std::vector<int> count(size_t(1) << k, 0);
    for (const Vec2f& p : pts) {
      const uint32_t cx = uint32_t(p.x * float(1u << a)), cy = uint32_t(p.y * float(1u << (k - a)));
      ++count[(size_t(cx) << (k - a)) | cy];
    }
    for (int c : count) bad += c != 1;
  }
  return bad;
}

TEST(Sampler, TwoDimensionalProjectionsAreStratified) {
  // Sobol pairs are used below kSobolDimensions (16); past it a sample is a
  // plain hash (sampler.h), which is uniform but not stratified: see
  // DimensionsPastTheSobolRangeAreUniform.
  static_assert(kSobolDimensions >= 16);
  int configurations = 0, violations = 0;
  for (const int k : {2, 4, 7, 10, 12}) {
    const uint32_t n = 1u << k;
    for (const uint64_t seed : kSeeds)
      for (const uint64_t key : kKeys)
        // dim 1: a pair that starts after a next_1d; dim 15: the last pair
        // that starts in the Sobol range.
        for (const uint32_t dim : {0u, 1u, 2u, 6u, kSobolDimensions - 2, kSobolDimensions - 1})
          for (const uint64_t block : {uint64_t(0), uint64_t(3)}) {  // [0, n) and the aligned [3n, 4n)
            std::vector<Vec2f> pts;
            for (uint32_t i = 0; i < n; ++i) pts.push_back(sample_2d(seed, key, block * n + i, dim));
            const int bad = net_violations(pts, k);
            violations += bad;
            ++configurations;
            EXPECT_EQ(bad, 0) << "k=" << k << " seed=" << seed << " key=" << key << " dim=" << dim
                              << " block=" << block;
          }
  }
  std::printf("stratification: %d point sets (k = 2..12, dims 0..15, all k+1 shapes 2^a x 2^(k-a) each): %d cells with != 1 point\n",
              configurations, violations);
  RecordProperty("violations", violations);
}

TEST(Sampler, OneDimensionalPrefixesAreStratified) {
  // next_1d over the first 2^k indices: one point in each interval of 2^-k,
  // so the KS distance to uniform is at most 2^-k.
  double worst_ratio = 0;
  for (const int k : {4, 8, 12, 16}) {
    const uint32_t n = 1u << k;
    for (const uint32_t dim : {0u, 1u, 5u}) {
      std::vector<int> count(n, 0);
      std::vector<double> v;
      for (uint32_t i = 0; i < n; ++i) {
        const float x = sample_1d(3, 77, i, dim);
        ++count[uint32_t(x * float(n))];
        v.push_back(x);
      }
      for (int c : count) ASSERT_EQ(c, 1) << "k=" << k << " dim=" << dim;
      worst_ratio = std::max(worst_ratio, ks_statistic_uniform(v) * n);
    }
  }
  std::printf("1D prefixes of 2^k indices: one point per 2^-k interval; max KS distance = %.3f / 2^k (bound 1)\n",
              worst_ratio);
  EXPECT_LE(worst_ratio, 1.0 + 1e-6);
}

double correlation(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = double(a.size());
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= n, mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

TEST(Sampler, DimensionsAndPixelsAreDecorrelated) {
  // Pearson correlation over n = 2^16 indices from 0 (or 2^16 neighbouring
  // keys at index 0). For independent uniforms its standard deviation is
  // 1/sqrt(n) = 0.0039; independently scrambled and shuffled stratified
  // sequences do no worse. Tolerance 4.5/sqrt(n) = 0.0176, two-sided p = 7e-6
  // per pair, so the 12 pairs together fail by chance with probability < 1e-4.
  const int n = 1 << 16;
  std::vector<double> d0x(n), d0y(n), d2x(n), d2y(n), d6x(n), d20x(n), d20y(n), one0(n), one1(n), pix0(n), pix1(n),
      pix_far(n);
  for (int i = 0; i < n; ++i) {
    Sampler s(5, Stream::Camera, 4242, i);
    const Vec2f a = s.next_2d(), b = s.next_2d();
    s.set_dimension(6);
    d0x[i] = a.x, d0y[i] = a.y, d2x[i] = b.x, d2y[i] = b.y, d6x[i] = s.next_2d().x;
    s.set_dimension(20);  // past the Sobol range: hashed
    const Vec2f h = s.next_2d();
    d20x[i] = h.x, d20y[i] = h.y;
    Sampler t(5, Stream::Camera, 4242, i);
    one0[i] = t.next_1d(), one1[i] = t.next_1d();
    // Neighbouring pixels (keys k and k + 1, and k + width) at the same index and dimension.
    pix0[i] = sample_1d(5, uint64_t(i), 0, 0, Stream::Camera);
    pix1[i] = sample_1d(5, uint64_t(i) + 1, 0, 0, Stream::Camera);
    pix_far[i] = sample_1d(5, uint64_t(i) + 640, 0, 0, Stream::Camera);
  }
  const struct {
    const char* name;
    const std::vector<double>&a, &b;
  } pairs[] = {{"dim0.x vs dim2.x", d0x, d2x}, {"dim0.y vs dim2.y", d0y, d2y}, {"dim0.x vs dim2.y", d0x, d2y},
               {"dim0.y vs dim2.x", d0y, d2x}, {"dim0.x vs dim6.x", d0x, d6x}, {"dim2.x vs dim6.x", d2x, d6x},
               {"1d dim0 vs dim1", one0, one1}, {"dim0.x vs dim0.y", d0x, d0y}, {"pixel k vs k+1", pix0, pix1},
               {"pixel k vs k+640", pix0, pix_far}, {"dim0.x vs dim20.x", d0x, d20x},
               {"dim20.x vs dim20.y", d20x, d20y}};
  const double tol = 4.5 / std::sqrt(double(n));
  std::printf("correlations over 2^16 (tolerance %.4f):", tol);
  for (const auto& p : pairs) {
    const double r = correlation(p.a, p.b);
    std::printf(" %s %+.4f;", p.name, r);
    EXPECT_LT(std::fabs(r), tol) << p.name;
  }
  std::printf("\n");
}

TEST(Sampler, DimensionsPastTheSobolRangeAreUniform) {
  // Past kSobolDimensions a value is a 64-bit hash of (key, index, dim): over
  // the indices of one pixel it must be uniform (KS, 2^14 values, critical
  // value for 0.01 over 3 dims by Sidak: 1.79 / sqrt(n) = 0.0140), in [0, 1),
  // and still depend on the index (no repeats in 2^14 values beyond chance).
  const int n = 1 << 14;
  const double crit = ks_critical_value(test::sidak_alpha(0.01, 3), n);
  for (const uint32_t dim : {kSobolDimensions, kSobolDimensions + 1, 40u}) {
    std::vector<double> v(n);
    std::set<float> distinct;
    for (int i = 0; i < n; ++i) {
      v[i] = sample_1d(13, 999, uint64_t(i), dim, Stream::Camera);
      ASSERT_LT(v[i], 1.0);
      distinct.insert(float(v[i]));
    }
    const double d = ks_statistic_uniform(v);
    // 2^14 values on a 2^24 lattice: expected repeats n^2 / 2^25 = 8.
    std::printf("hashed dim %u: KS D = %.4f over 2^14 indices (critical %.4f), %zu distinct values\n", dim, d, crit,
                distinct.size());
    EXPECT_LT(d, crit);
    EXPECT_GE(distinct.size(), size_t(n - 40));
  }
}

TEST(Sampler, AtIndexKeepsTheDimension) {
  Sampler s(9, Stream::Camera, 31, 4);
  s.next_2d();
  s.next_1d();
  ASSERT_EQ(s.dimension(), 3u);
  Sampler t = s.at_index(1000);
  const uint32_t kept = t.dimension();
  EXPECT_EQ(kept, 3u);
  EXPECT_EQ(t.index(), 1000u);
  // It continues exactly like a fresh sampler at that index moved to dimension 3.
  Sampler fresh(9, Stream::Camera, 31, 1000);
  fresh.set_dimension(3);
  for (int k = 0; k < 10; ++k) {
    const Vec2f a = t.next_2d(), b = fresh.next_2d();
    EXPECT_EQ(a.x, b.x);
    EXPECT_EQ(a.y, b.y);
    EXPECT_EQ(t.next_1d(), fresh.next_1d());
  }
  // The original stream is untouched.
  EXPECT_EQ(s.index(), 4u);
  EXPECT_EQ(s.dimension(), 3u);
  std::printf("at_index: dimension %u kept, index %llu, 30 values equal to a fresh sampler at dimension 3\n",
              kept, (unsigned long long)t.index());
}

TEST(Sampler, OneDimensionalUniformityKolmogorovSmirnov) {
  // Across pixels (keys 0..n-1) at one index and dimension the values are
  // independent draws, so the KS statistic follows Kolmogorov's law: critical
  // value sqrt(-ln(alpha/2)/2) / sqrt(n) = 1.628 / sqrt(n) at alpha = 0.01, for
  // n = 20000: 0.0115. Four such tests (two dims x two indices), each at 0.0025
  // (Sidak for 0.01 overall): critical value 1.83 / sqrt(n) = 0.0129.
  const int n = 20000;
  const double crit = ks_critical_value(test::sidak_alpha(0.01, 4), n);
  for (const uint32_t dim : {0u, 7u})
    for (const uint64_t index : {uint64_t(0), uint64_t(5)}) {
      std::vector<double> v(n);
      for (int k = 0; k < n; ++k) v[k] = sample_1d(11, uint64_t(k), index, dim, Stream::Camera);
      const double d = ks_statistic_uniform(v);
      std::printf("KS across %d pixels, dim %u, index %llu: D = %.4f (critical %.4f)\n", n, dim,
                  (unsigned long long)index, d, crit);
      EXPECT_LT(d, crit);
    }
}

// --- Building blocks and warps -------------------------------------------------

TEST(Sobol, SecondDimensionAndOwenScramble) {
  // Sobol dimension 2 (x + 1): 0, 1/2, 3/4, 1/4, 5/8, 1/8, 3/8, 7/8.
  const double expected[] = {0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875};
  for (uint32_t i = 0; i < 8; ++i) EXPECT_EQ(sobol_2d_component(i, 1) * 0x1p-32, expected[i]);
  for (uint32_t i = 0; i < 8; ++i) EXPECT_EQ(sobol_2d_component(i, 0) * 0x1p-32, (i & 1) * 0.5 + (i & 2) * 0.125 + (i & 4) * 0.03125);
  // Owen scrambling: the top m output bits depend only on the top m input bits,
  // and permute them (checked for m = 10 with random low bits).
  std::mt19937 rng(1);
  for (const uint32_t seed : {0u, 1u, 0x9e3779b9u}) {
    std::set<uint32_t> tops;
    for (uint32_t j = 0; j < 1024; ++j) {
      const uint32_t top = nested_uniform_scramble(j << 22, seed) >> 22;
      tops.insert(top);
      for (int r = 0; r < 4; ++r) EXPECT_EQ(nested_uniform_scramble((j << 22) | (rng() >> 10), seed) >> 22, top);
    }
    EXPECT_EQ(tops.size(), 1024u);
    std::printf("Owen scramble, seed %#x: top 10 bits a permutation (%zu distinct), independent of the 22 low bits\n",
                seed, tops.size());
  }
}

TEST(Warps, MapTheSquareUniformly) {
  // Independent uniform inputs; each warp's output statistic must be U[0,1)
  // under its density: KS with critical value for 0.01 over the 8 tests (Sidak).
  std::mt19937_64 rng(2);
  auto u01 = [&] { return float(rng() >> 40) * 0x1p-24f; };
  const int n = 20000;
  const double crit = ks_critical_value(test::sidak_alpha(0.01, 8), n);
  std::vector<double> disk_r2(n), disk_phi(n), cos_z2(n), cos_phi(n), sph_z(n), sph_phi(n), tri_b0(n), tri_b2(n);
  int bad = 0;
  for (int k = 0; k < n; ++k) {
    const Vec2f u{u01(), u01()};
    const Vec2f d = sample_disk_concentric(u);
    const double r2 = double(d.x) * d.x + double(d.y) * d.y;
    bad += r2 > 1 + 1e-6;
    disk_r2[k] = std::min(r2, 1.0);  // uniform disk: r^2 ~ U[0,1]
    disk_phi[k] = (std::atan2(d.y, d.x) + kPi) / (2 * kPi);
    const Vec3 c = sample_cosine_hemisphere(u);
    bad += !(c.z >= 0) || std::fabs(length(c) - 1) > 1e-6;
    cos_z2[k] = double(c.z) * c.z;  // cosine-weighted: cos^2 theta ~ U[0,1]
    cos_phi[k] = (std::atan2(c.y, c.x) + kPi) / (2 * kPi);
    EXPECT_NEAR(cosine_hemisphere_pdf(c.z), c.z / kPi, 1e-7);
    const Vec3 s = sample_uniform_sphere(u);
    bad += std::fabs(length(s) - 1) > 1e-6;
    sph_z[k] = 0.5 * (1 + s.z);
    sph_phi[k] = (std::atan2(s.y, s.x) + kPi) / (2 * kPi);
    const Vec2f b = sample_uniform_triangle(u);
    const double b2 = 1.0 - b.x - b.y;
    bad += b.x < 0 || b.y < 0 || b2 < -1e-7;
    // Uniform on the triangle: each barycentric has density 2 (1 - b), cdf 1 - (1 - b)^2.
    tri_b0[k] = 1 - (1 - b.x) * (1 - b.x);
    tri_b2[k] = 1 - (1 - b2) * (1 - b2);
  }
  EXPECT_EQ(bad, 0);
  EXPECT_FLOAT_EQ(kUniformSpherePdf, float(1 / (4 * 3.14159265358979)));
  const struct {
    const char* name;
    const std::vector<double>& v;
  } stats[] = {{"disk r^2", disk_r2},     {"disk phi", disk_phi},     {"cosine z^2", cos_z2},
               {"cosine phi", cos_phi},   {"sphere z", sph_z},        {"sphere phi", sph_phi},
               {"triangle b0", tri_b0},   {"triangle b2", tri_b2}};
  std::printf("warps, KS over %d (critical %.4f):", n, crit);
  for (const auto& st : stats) {
    const double d = ks_statistic_uniform(st.v);
    std::printf(" %s %.4f;", st.name, d);
    EXPECT_LT(d, crit) << st.name;
  }
  std::printf("\n");
}

}  // namespace
}  // namespace snell

// The concentric map's quarter-range sin and cos against libm, over its whole
// domain: within 2 float ulps of 1, so the warp is as good as with sincosf.
TEST(Warps, QuarterRangeSinCosMatchesLibm) {
  double worst = 0;
  for (int i = -100000; i <= 100000; ++i) {
    const float a = float(i) / 100000.0f * (snell::kPi / 4);
    const snell::Vec2f cs = snell::cos_sin_quarter(a);
    worst = std::max({worst, std::fabs(double(cs.x) - std::cos(double(a))), std::fabs(double(cs.y) - std::sin(double(a)))});
  }
  std::printf("quarter-range sin/cos: worst absolute error %.2e\n", worst);
  EXPECT_LT(worst, 2.5e-7);
}
