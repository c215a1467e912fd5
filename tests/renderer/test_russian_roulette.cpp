// Russian roulette on the eta-free throughput (README, "Integrators": from
// rr_depth on, the path tracer's roulette uses the throughput with the eta^2
// factors divided out, so crossing water does not end paths).
//
// The eta^2 factors are the only difference between eta_scaling on and off,
// and roulette is the only decision that could see them. So with the same
// seed the two renders must trace exactly the same paths: the same number of
// rays. Roulette on the full throughput would survive with probability
// beta.max() scaled by 1/1.33^2 after the camera path leaves the water and by
// 1.33^2 after it enters, and the ray counts would differ.
//
// What the rule buys is measured against that variant itself, which the
// integrator keeps for tests only (PathSettings::roulette_on_full_throughput,
// no scene parameter): both are unbiased, the variant costs variance under
// water.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "core/parallel.h"
#include "integrators/path.h"
#include "integrators/path_reference.h"
#include "support.h"

namespace snell::test {
namespace {

// Roulette from the first bounce on, deep paths: every bounce past the
// camera's is a roulette decision.
const std::vector<std::pair<std::string, std::string>> kRoulette = {{"rr_depth", "1"}, {"max_depth", "64"}};

std::vector<std::pair<std::string, std::string>> with(std::vector<std::pair<std::string, std::string>> params,
                                                      const std::string& name, const std::string& value) {
  params.push_back({name, value});
  return params;
}

TEST(RussianRoulette, DecisionsIgnoreTheEtaFactor) {
  // Camera under water (paths leave it: beta x 1/1.33^2) and above it (paths
  // enter it: beta x 1.33^2).
  for (const char* name : {"underwater", "underwater_reverse"}) {
    auto scene = build(example_scene(name, 48, 36));
    const RenderResult on = render(scene, "pt", 8, with(kRoulette, "eta_scaling", "true"));
    const RenderResult off = render(scene, "pt", 8, with(kRoulette, "eta_scaling", "false"));
    const double ratio = image_mean(on.stats).mean / image_mean(off.stats).mean;
    std::printf("%s: %llu rays with eta^2, %llu without; image mean ratio %.4f\n", name,
                (unsigned long long)on.record.rays(), (unsigned long long)off.record.rays(), ratio);
    EXPECT_EQ(on.record.camera_paths(), off.record.camera_paths()) << name;
    EXPECT_EQ(on.record.rays(), off.record.rays()) << name << ": roulette saw the eta^2 factor";
    // The factor itself does reach the image (else the check above says nothing):
    // most light crosses the water once, so the ratio is near 1.33^2 or its inverse.
    EXPECT_GT(std::fabs(std::log(ratio)), 0.25) << name;
  }
}

// Roulette from the first bounce changes no region of the pool beyond noise,
// compared with no roulette at all (rr_depth = max_depth). 4.5 combined
// standard errors from 16 batches, 12 regions: a correct renderer fails with
// probability < 1e-4.
TEST(RussianRoulette, IsUnbiased) {
  auto scene = build(example_scene("underwater", 48, 36));
  const BatchedRegions rr = render_batched(scene, "pt", kRoulette, 16, 8, 4, 3);
  const BatchedRegions none = render_batched(scene, "pt", {{"rr_depth", "64"}, {"max_depth", "64"}}, 16, 8, 4, 3);
  double worst = 0;
  for (size_t i = 0; i < rr.regions.size(); ++i) {
    const double se = std::hypot(rr.regions[i].standard_error, none.regions[i].standard_error);
    const double diff = std::fabs(rr.regions[i].mean - none.regions[i].mean);
    worst = std::max(worst, diff / se);
    EXPECT_LE(diff, 4.5 * se) << "region " << i;
  }
  std::printf("roulette from depth 1 against none: worst region %.2f standard errors; %llu rays against %llu\n", worst,
              (unsigned long long)rr.record.rays(), (unsigned long long)none.record.rays());
  // Roulette must actually end paths for this to test it.
  EXPECT_LT(rr.record.rays(), none.record.rays() * 9 / 10);
}

// --- Against roulette on the full throughput ----------------------------------------
//
// underwater_reverse: the camera above the water, the light and everything it
// lights under it. A camera path that refracts into the water carries
// 1 / 1.33^2 = 0.57 of its throughput from then on. split 1, so that the first
// bounce gives its one ray the whole throughput and the full throughput
// differs from the eta-free one by the eta^2 factor alone (at split s it would
// also carry the 1 / s share). rr_depth 1: roulette decides at every hit after
// the first bounce.
const std::vector<std::pair<std::string, std::string>> kUnderWater = {
    {"rr_depth", "1"}, {"max_depth", "64"}, {"split", "1"}};

PathSettings settings_for(const std::shared_ptr<const Scene>& scene, bool full_throughput) {
  // The defaults from scene.proto, as Renderer::create fills them in.
  PathSettings s = path_settings(Renderer::create(scene, integrator_from_params("pt", kUnderWater))->config());
  s.roulette_on_full_throughput = full_throughput;
  return s;
}

// The batched loop over the whole image on this thread, as PathTracer runs it on each of its threads.
TileBuffer render_batched_loop(const std::shared_ptr<const Scene>& scene, const PathSettings& settings, uint32_t spp,
                               uint64_t seed, Counters& counters) {
  const KernelScene kernel_scene(*scene);
  PathBatch batch(*scene, kernel_scene, settings, {});
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  TileBuffer out(full);
  ScopedFlushDenormals ftz;
  batch.run({full, 0, spp, seed}, out, nullptr, counters);
  return out;
}

TileBuffer render_reference_loop(const std::shared_ptr<const Scene>& scene, const PathSettings& settings,
                                 uint32_t spp, uint64_t seed, Counters& counters) {
  const Rect full{0, 0, image_width(*scene), image_height(*scene)};
  TileBuffer out(full);
  ReferencePathTracer(*scene, settings).render({full, 0, spp, seed}, out, 1, counters);
  return out;
}

// The batched loop and the reference play the same roulette, eta-free or on
// the full throughput: at split 1 they agree pixel for pixel (as
// test_batched_path.cpp's SameSeedGivesTheSamePixels: at least 99%, since
// Embree may report another primitive for a ray on an edge alone than in a
// packet), and the variant changes which paths end in both.
TEST(RussianRoulette, BothLoopsPlayTheSameRoulette) {
  const auto scene = build(example_scene("underwater_reverse", 40, 30));
  uint64_t rays[2] = {0, 0};
  for (const bool full : {false, true}) {
    const PathSettings settings = settings_for(scene, full);
    Counters batched_counters, reference_counters;
    const TileBuffer a = render_batched_loop(scene, settings, 4, 9, batched_counters);
    const TileBuffer b = render_reference_loop(scene, settings, 4, 9, reference_counters);
    size_t same = 0;
    const size_t pixels = a.samples().size();
    for (size_t i = 0; i < pixels; ++i)
      same += a.sum()[3 * i] == b.sum()[3 * i] && a.sum()[3 * i + 1] == b.sum()[3 * i + 1] &&
              a.sum()[3 * i + 2] == b.sum()[3 * i + 2];
    std::printf("roulette on the %s throughput: %zu of %zu pixels bit-identical; rays %llu batched, %llu reference\n",
                full ? "full" : "eta-free", same, pixels, (unsigned long long)batched_counters.rays,
                (unsigned long long)reference_counters.rays);
    EXPECT_GE(double(same), 0.99 * double(pixels)) << (full ? "full" : "eta-free");
    EXPECT_TRUE(a.samples() == b.samples());
    rays[full] = reference_counters.rays;
  }
  // The variant ends paths under water in the reference loop too (the batched
  // loop's count is checked in the test below).
  EXPECT_LT(rays[1], rays[0] * 95 / 100);
}

// The distance along o + t d to a scene quad, infinity if the ray misses it.
double quad_distance(const v1::Quad& q, Vec3d o, Vec3d d) {
  auto v = [](const google::protobuf::RepeatedField<float>& f) { return Vec3d{f[0], f[1], f[2]}; };
  auto sub = [](Vec3d a, Vec3d b) { return Vec3d{a.x - b.x, a.y - b.y, a.z - b.z}; };
  auto dot = [](Vec3d a, Vec3d b) { return a.x * b.x + a.y * b.y + a.z * b.z; };
  auto cross = [](Vec3d a, Vec3d b) { return Vec3d{a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x}; };
  const Vec3d c = v(q.corner()), eu = v(q.edge_u()), ev = v(q.edge_v()), n = cross(eu, ev);
  const double t = dot(sub(c, o), n) / dot(d, n);
  if (!(t > 0)) return INFINITY;
  const Vec3d w = sub({o.x + t * d.x, o.y + t * d.y, o.z + t * d.z}, c);
  const double a = dot(cross(w, ev), n) / dot(n, n), b = dot(cross(eu, w), n) / dot(n, n);
  return a >= 0 && a <= 1 && b >= 0 && b <= 1 ? t : INFINITY;
}
// Pixels whose camera rays, through all four of their corners, meet the quad
// named `surface` before any other: every sample of the pixel enters the
// water there. From the scene's description in double, not from the renderer.
std::vector<uint8_t> pixels_seen_through(const v1::Scene& desc, const std::string& surface) {
  const PinholeReference camera(desc.camera());
  const int w = int(desc.camera().width()), h = int(desc.camera().height());
  std::vector<uint8_t> mask(size_t(w) * h, 0);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      bool through = true;
      for (int corner = 0; corner < 4 && through; ++corner) {
        const Vec3d d = camera.direction(x + corner % 2, y + corner / 2);
        double nearest = INFINITY;
        std::string first;
        for (const v1::Shape& s : desc.shapes()) {
          EXPECT_TRUE(s.has_quad()) << "the scene was all quads when this test was written";
          const double t = quad_distance(s.quad(), camera.position(), d);
          if (t < nearest) nearest = t, first = s.name();
        }
        through = first == surface;
      }
      mask[size_t(y) * w + x] = through;
    }
  return mask;
}

// Over the masked pixels: the mean of the channel average, and the mean
// per-pixel variance of one sample (of the channels, averaged).
struct UnderWater {
  double mean = 0, sample_variance = 0;
};
UnderWater under_water(const ImageStats& s, const std::vector<uint8_t>& mask) {
  UnderWater u;
  size_t n = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    if (!mask[i]) continue;
    for (int c = 0; c < 3; ++c) {
      u.mean += s.rgb[3 * i + c] / 3.0;
      u.sample_variance += double(s.variance[3 * i + c]) * s.samples[i] / 3.0;  // variance of the mean x n
    }
    ++n;
  }
  u.mean /= double(n);
  u.sample_variance /= double(n);
  return u;
}

// Why the variant costs variance: under water its first roulette decision
// sees 0.57 of the throughput the eta-free rule sees (about 0.73: the water's
// transmission times the floor's albedo 0.75), so a path survives it with
// probability 0.41 instead of 0.73 and a survivor carries 1 / 0.41 of its
// weight instead of 1 / 0.73. That raises the second moment of everything
// past the first bounce. Survivors are renormalised, so later decisions do
// not differ. Both estimators stay unbiased.
//
// (a) Unbiased: 16 seeds per variant, disjoint, so 32 independent estimates of
// the under-water mean; z = the difference of the means over their combined
// standard error, each from its 16 estimates' spread. With no bias z follows
// Student's t with about 26 (Welch) degrees of freedom: P(|z| > 4) < 1e-3.
// 4 standard errors are about 1% of the mean here.
// (b) The cost: the mean per-pixel variance of a sample under water, full over
// eta-free, measured 1.53-1.59 at 32x24 to 64x48 and 16-32 spp x 16 seeds
// (its standard error from the seeds' spread about 0.02); the bound 1.3 is
// more than 10 standard errors below and far above the 1 that the same rule
// in both would give. The variant traces fewer rays (it ends more paths:
// 17% fewer here), so the variance alone could overstate its cost: the
// efficiency per ray, 1 / (variance x rays), rays counted and not timed,
// is 1.28-1.33 times the variant's for the eta-free rule; the bound is 1.15.
TEST(RussianRoulette, FullThroughputIsUnbiasedButCostsVarianceUnderWater) {
  const v1::Scene desc = example_scene("underwater_reverse", 64, 48);
  const auto scene = build(desc);
  const std::vector<uint8_t> water = pixels_seen_through(desc, "water surface");
  size_t seen = 0;
  for (uint8_t m : water) seen += m;
  ASSERT_GT(seen, water.size() / 3) << "most of the image looks into the pool";
  constexpr int kSeeds = 16;
  constexpr uint32_t kSpp = 16;
  std::vector<double> means[2], variances[2];
  uint64_t rays[2] = {0, 0};
  for (const bool full : {false, true}) {
    const PathSettings settings = settings_for(scene, full);
    for (int k = 0; k < kSeeds; ++k) {
      Counters counters;
      const UnderWater u =
          under_water(image_stats(render_batched_loop(scene, settings, kSpp, 100 + 2 * k + full, counters)), water);
      means[full].push_back(u.mean);
      variances[full].push_back(u.sample_variance);
      rays[full] += counters.rays;
    }
  }
  const RegionMean eta_free = mean_of_batches(means[0]), full = mean_of_batches(means[1]);
  const RegionMean var_eta_free = mean_of_batches(variances[0]), var_full = mean_of_batches(variances[1]);
  const double z = (full.mean - eta_free.mean) / std::hypot(full.standard_error, eta_free.standard_error);
  const double variance_ratio = var_full.mean / var_eta_free.mean;
  const double efficiency_ratio = variance_ratio * double(rays[1]) / double(rays[0]);
  std::printf("%zu of %zu pixels under water; mean there: eta-free %.5f +- %.5f, full %.5f +- %.5f, z = %.2f\n", seen,
              water.size(), eta_free.mean, eta_free.standard_error, full.mean, full.standard_error, z);
  std::printf("variance of a sample: eta-free %.5f +- %.5f, full %.5f +- %.5f, ratio %.3f\n", var_eta_free.mean,
              var_eta_free.standard_error, var_full.mean, var_full.standard_error, variance_ratio);
  std::printf("rays: eta-free %llu, full %llu; efficiency per ray, eta-free over full: %.3f\n",
              (unsigned long long)rays[0], (unsigned long long)rays[1], efficiency_ratio);
  EXPECT_LT(std::fabs(z), 4.0) << "roulette on the full throughput should be as unbiased as the eta-free one";
  EXPECT_LT(rays[1], rays[0] * 95 / 100) << "the variant should end more paths under water";
  EXPECT_GT(variance_ratio, 1.3) << "the eta-free rule should cost less variance under water";
  EXPECT_GT(efficiency_ratio, 1.15) << "the eta-free rule should be more efficient per ray under water";
}

}  // namespace
}  // namespace snell::test
