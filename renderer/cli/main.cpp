// The `snell` command: render a scene to EXR or PNG, or report what a scene
// uses and what was built for it. Bad input exits with code 2.
#include <time.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <iterator>
#include <sstream>

#include <CLI/CLI.hpp>
#include <google/protobuf/util/json_util.h>

#include "progress.h"
#include "snell/image.h"
#include "snell/render.h"
#include "snell/scene.h"

namespace {

using namespace snell;

struct RenderArgs {
  std::string scene;
  std::string integrator = "pt";
  uint64_t samples = 16;
  int threads = 0;
  uint64_t seed = 0;
  int tile_size = 32;
  std::vector<std::string> params;
  std::string output = "out.exr";
  std::string stats;
  bool quiet = false;
  bool samples_set = false;  // --spp/--passes given: with a budget, the most to render
  double target_error = 0;   // --target-error: stop at this rel. error (sqrt relMSE) estimate
  double time_budget = 0;    // --time-budget: stop at this many seconds from the start
};

// How long ago this process started, by the kernel's clock: the dynamic
// loading and static set-up before main take most of a second on a loaded
// machine (measured: `snell --help` 0.6-0.9 s), and a time budget is the
// command's wall time. 0 where /proc cannot say.
double process_age_seconds() {
  std::ifstream in("/proc/self/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t paren = stat.rfind(')');  // the command name may hold spaces
  if (paren == std::string::npos) return 0;
  std::istringstream fields(stat.substr(paren + 2));
  std::string field;
  for (int i = 3; i < 22 && fields >> field; ++i) {}  // fields 3..21
  unsigned long long start_ticks = 0;
  timespec now{};
  if (!(fields >> start_ticks) || clock_gettime(CLOCK_BOOTTIME, &now) != 0) return 0;
  const double age = double(now.tv_sec) + now.tv_nsec * 1e-9 - double(start_ticks) / double(sysconf(_SC_CLK_TCK));
  return age > 0 && age < 60 ? age : 0;
}

// The error estimate as the EXR's attributes and the summary line print it.
ImageMetadata error_metadata(const ErrorEstimate& e, bool biased) {
  ImageMetadata m;
  m.numbers = {{"snell:rel_error", e.rel_error()},
               {"snell:rel_error_low", std::sqrt(e.rel_mse_low)},
               {"snell:rel_error_high", std::sqrt(e.rel_mse_high)},
               {"snell:replicas", double(kReplicas)}};
  m.text = {{"snell:error_kind", biased ? "variance only" : "variance (unbiased estimator)"}};
  return m;
}

std::vector<std::pair<std::string, std::string>> split_params(const std::vector<std::string>& params) {
  std::vector<std::pair<std::string, std::string>> out;
  for (const auto& p : params) {
    const auto eq = p.find('=');
    if (eq == std::string::npos || eq == 0) throw InputError("params", "expected name=value, got '" + p + "'");
    out.emplace_back(p.substr(0, eq), p.substr(eq + 1));
  }
  return out;
}

std::string to_json(const google::protobuf::Message& m) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.add_whitespace = true;
  options.always_print_primitive_fields = true;
  std::string out;
  (void)google::protobuf::util::MessageToJsonString(m, &out, options);
  return out;
}

std::shared_ptr<const Scene> load(const std::string& path) {
  std::string base;
  v1::Scene desc = load_scene_file(path, &base);
  return build_scene(make_device(), desc, files_relative_to(base));
}

int run_render(const RenderArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  check_output_path(a.output);
  auto scene = load(a.scene);
  auto renderer = Renderer::create(scene, integrator_from_params(a.integrator, split_params(a.params)));
  const int w = image_width(*scene), h = image_height(*scene);
  cli::Progress progress(uint64_t(w) * h * a.samples, isatty(STDERR_FILENO) && !a.quiet);
  ImageOptions options;
  options.samples = a.samples;
  options.seed = a.seed;
  options.threads = a.threads;
  options.tile_size = a.tile_size;
  if (!a.quiet) options.on_progress = [&](const ImageProgress& p) { progress.update(p); };
  const bool open_ended = a.target_error > 0 || a.time_budget > 0;
  // An open-ended render without --spp may go on for long: its cap is high.
  if (open_ended && !a.samples_set) options.samples = uint64_t(1) << 20;
  RenderBudget budget;
  // The budget is the command's wall time: process start-up and scene loading included.
  budget.start = t0 - std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                          std::chrono::duration<double>(process_age_seconds()));
  budget.target_rel_error = a.target_error;
  budget.time_budget_s = a.time_budget;
  if (!open_ended) budget.target_rel_error = budget.time_budget_s = 0;
  v1::RenderStats stats;
  // A fixed render is one round of every unit; an open-ended one, rounds until its terms are met.
  BudgetResult result;
  if (open_ended) {
    result = render_to_budget(*renderer, options, budget, stats);
  } else {
    result.image = render_image(*renderer, options, stats);
    result.estimate = error_estimate(result.image);
    result.samples = options.samples;
  }
  progress.finish(stats.seconds());
  write_image(a.output, result.image, error_metadata(result.estimate, integrator_facts(a.integrator).biased()));
  if (!a.stats.empty()) {
    std::ofstream(a.stats) << to_json(stats) << "\n";
  }
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!a.quiet) {
    std::fprintf(stderr, "%s: %dx%d, %llu %s, %.2fs render (%.2fs total), %.1f Mrays/s, %llu NaN/Inf samples dropped\n",
                 a.output.c_str(), w, h, (unsigned long long)result.samples, integrator_facts(a.integrator).unit().c_str(),
                 stats.seconds(), total, stats.rays_per_second() * 1e-6,
                 (unsigned long long)stats.nonfinite_samples());
    const ErrorEstimate& e = result.estimate;
    std::fprintf(stderr, "rel. error %.4g (95%% interval %.4g to %.4g, from %u replicas)%s\n", e.rel_error(),
                 std::sqrt(e.rel_mse_low), std::sqrt(e.rel_mse_high), kReplicas,
                 integrator_facts(a.integrator).biased() ? ", variance only: the bias of pm's radius is not in it" : "");
  }
  return 0;
}

struct InfoArgs {
  std::string scene;
  bool json = false;
  std::string integrator = "pt";
  std::vector<std::string> params;
};

// For a photon-mapped job, build pass 1's map and render that pass once, to
// report what the job would build and how long a pass takes.
void print_photon_info(const std::shared_ptr<const Scene>& scene, const InfoArgs& a) {
  auto renderer = Renderer::create(scene, integrator_from_params(a.integrator, split_params(a.params)));
  ImageOptions options;
  options.samples = 1;
  v1::RenderStats stats;
  render_image(*renderer, options, stats);
  std::printf("photon map   %llu photons emitted, %llu stored, %.2f MB, build %.3fs\n",
              (unsigned long long)stats.photons_emitted(), (unsigned long long)stats.photons_stored(),
              stats.photon_map_bytes() / 1e6, stats.photon_build_seconds());
  std::printf("gather       %.3fs for one pass over the image\n", stats.gather_seconds());
}

int run_info(const InfoArgs& a) {
  const std::string& path = a.scene;
  auto scene = load(path);
  const v1::BuildReport& r = build_report(*scene);
  if (a.json) {
    std::cout << to_json(r) << "\n";
    return 0;
  }
  auto list = [](const auto& items) {
    std::string s;
    for (const auto& i : items) s += (s.empty() ? "" : ", ") + i;
    return s.empty() ? std::string("none") : s;
  };
  std::printf("scene        %s\n", path.c_str());
  std::printf("image        %dx%d\n", image_width(*scene), image_height(*scene));
  std::printf("shapes       %llu (%llu triangles, %llu quads, %llu spheres; %llu degenerate dropped)\n",
              (unsigned long long)r.shapes(), (unsigned long long)r.triangles(), (unsigned long long)r.quads(),
              (unsigned long long)r.spheres(), (unsigned long long)r.degenerate_primitives());
  std::printf("vertices     %llu (%llu with shading normals stored)\n", (unsigned long long)r.vertices(),
              (unsigned long long)r.shading_normal_vertices());
  std::printf("materials    %s\n", list(r.materials()).c_str());
  std::printf("lights       %llu area, %llu point, environment %s; selection table %s\n",
              (unsigned long long)r.area_lights(), (unsigned long long)r.point_lights(), r.environment() ? "yes" : "no",
              r.light_distribution() ? "built" : "not needed");
  std::printf("embree       %s\n", list(r.embree_geometries()).c_str());
  std::printf("memory       BVH %.2f MB, scene arrays %.2f MB\n", r.bvh_bytes() / 1e6, r.scene_bytes() / 1e6);
  std::printf("time         load %.3fs, build %.3fs\n", r.load_seconds(), r.build_seconds());
  if (integrator_facts(a.integrator).pass_major()) print_photon_info(scene, a);
  else std::printf("photon map   none: built only for --integrator pm (try snell info --integrator pm)\n");
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"snell: an Embree path tracer and photon mapper"};
  app.require_subcommand(1);
  RenderArgs r;
  auto* render = app.add_subcommand("render", "render a scene to EXR (or a PNG preview)");
  render->add_option("scene", r.scene, "scene JSON (the protobuf JSON mapping of snell.v1.Scene)")->required();
  render->add_option("--integrator", r.integrator, "one of " + integrator_names() + " (see below)")
      ->capture_default_str();
  auto* spp = render->add_option("--spp,--passes", r.samples,
                                 "the budget, in the integrator's unit (see below); with a target or time budget, "
                                 "the most to render")
      ->capture_default_str()
      ->check(CLI::Range(uint64_t(1), uint64_t(1) << 32));
  render->add_option("--target-error", r.target_error,
                     "stop as soon as the estimated relative error sqrt(relMSE) is at most this (from 16 units on)")
      ->check(CLI::Range(1e-6, 1.0));
  render->add_option("--time-budget", r.time_budget, "stop within this many seconds of the command's start")
      ->check(CLI::Range(1e-3, 1e7));
  render->add_option("--threads", r.threads, "render threads; 0 uses every core")->capture_default_str();
  render->add_option("--seed", r.seed, "random seed; the image depends only on scene, seed and samples")
      ->capture_default_str();
  render->add_option("--tile-size", r.tile_size, "tile edge in pixels; does not change the image")
      ->capture_default_str()
      ->check(CLI::Range(1, 4096));
  render->add_option("--param", r.params, "integrator parameter name=value (repeatable), see below");
  render->add_option("-o,--output", r.output, "output image: .exr (mean, variance, samples) or .png (sRGB preview)")
      ->capture_default_str();
  render->add_option("--stats", r.stats, "write the stats record (JSON) here");
  render->add_flag("-q,--quiet", r.quiet, "no progress output");
  render->footer("Integrator parameters (--param name=value):\n" + describe_integrators());

  InfoArgs i;
  auto* info = app.add_subcommand("info", "print what a scene uses and what is built for it");
  info->add_option("scene", i.scene, "scene JSON")->required();
  info->add_flag("--json", i.json, "print the build report as JSON");
  info->add_option("--integrator", i.integrator, "pm also builds a photon map and times one pass")
      ->capture_default_str();
  info->add_option("--param", i.params, "integrator parameter name=value (repeatable)");

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  try {
    r.samples_set = spp->count() > 0;
    if (*render) return run_render(r);
    return run_info(i);
  } catch (const InputError& e) {
    std::fprintf(stderr, "snell: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "snell: error: %s\n", e.what());
    return 1;
  }
}
