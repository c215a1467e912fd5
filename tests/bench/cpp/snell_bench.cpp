// snell-bench: measurements that need the library's internals.
//
//   snell-bench info SCENE
//       JSON: image size, primitive counts, bounding radius (the photon mapper's
//       default radius is 2% of it).
//   snell-bench throughput SCENE [--threads T] [--spp N] [--repeats R] [--param k=v]...
//       The path tracer's rays/s and paths/s (render_image, as the CLI runs it)
//       and, in the same process and alternating with it, the raw single-ray
//       Embree rate (Bvh::intersect / Bvh::occluded, thin wrappers of
//       rtcIntersect1 / rtcOccluded1) on a BVH built the same way over the same
//       primitives, replaying rays recorded with the path tracer's distribution
//       (ray_recorder.h), on the same number of threads. Prints JSON.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "embree/bvh.h"
#include "integrators/common.h"
#include "ray_recorder.h"
#include "scene/scene.h"
#include "snell/render.h"
#include "snell/scene.h"

namespace {

using namespace snell;
using Clock = std::chrono::steady_clock;

double since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

double cpu_seconds() {
  rusage u;
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// Wall and CPU seconds of f().
template <typename F>
std::pair<double, double> timed(F&& f) {
  const double c0 = cpu_seconds();
  const auto t0 = Clock::now();
  f();
  return {since(t0), cpu_seconds() - c0};
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n == 0 ? 0 : (n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]));
}

std::string json_list(const std::vector<double>& v) {
  std::string s = "[";
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  return s + "]";
}

struct Loaded {
  std::shared_ptr<Device> device;
  std::shared_ptr<const Scene> scene;
};

Loaded load(const std::string& path) {
  std::string base;
  v1::Scene desc = load_scene_file(path, &base);
  auto device = make_device();
  return {device, build_scene(device, desc, files_relative_to(base))};
}

// The scene's primitives, copied out through its public accessors, in the
// order the renderer hands them to Embree, so the BVH is built the same way.
struct CeilingGeometry {
  std::vector<float> tri_vertices, quad_vertices, spheres;
  std::vector<uint32_t> tri_indices, quad_indices;

  explicit CeilingGeometry(const Scene& scene) {
    const v1::BuildReport& r = scene.report();
    for (uint32_t t = 0; t < r.triangles(); ++t) {
      Vec3 p[3];
      scene.triangle(t, &p[0], &p[1], &p[2]);
      for (const Vec3& v : p) {
        tri_indices.push_back(uint32_t(tri_vertices.size() / 3));
        tri_vertices.insert(tri_vertices.end(), {v.x, v.y, v.z});
      }
    }
    for (uint32_t q = 0; q < r.quads(); ++q) {
      const QuadData& d = scene.quad(q);
      const uint32_t base = uint32_t(quad_vertices.size() / 3);
      for (Vec3 v : {d.corner, d.corner + d.edge_u, d.corner + d.edge_u + d.edge_v, d.corner + d.edge_v})
        quad_vertices.insert(quad_vertices.end(), {v.x, v.y, v.z});
      quad_indices.insert(quad_indices.end(), {base, base + 1, base + 2, base + 3});
    }
    for (uint32_t s = 0; s < r.spheres(); ++s) {
      const SphereData& d = scene.sphere(s);
      spheres.insert(spheres.end(), {d.center.x, d.center.y, d.center.z, d.radius});
    }
    tri_vertices.push_back(0);  // Embree reads 16 bytes for the last float3
    quad_vertices.push_back(0);
  }
  GeometryArrays arrays() const {
    GeometryArrays a;
    a.triangle_vertices = {tri_vertices.data(), tri_vertices.size() - 1};
    a.triangle_indices = tri_indices;
    a.quad_vertices = {quad_vertices.data(), quad_vertices.size() - 1};
    a.quad_indices = quad_indices;
    a.spheres = spheres;
    return a;
  }
};

// Replay rays on `threads` threads in chunks, as the renderer's rows are
// spread; returns the wall time and the hits seen (so nothing is optimised away).
template <typename F>
double replay(const std::vector<bench::RecordedRay>& rays, int threads, F&& trace, uint64_t* hits) {
  std::atomic<uint64_t> total{0};
  const auto start = Clock::now();
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
      ScopedFlushDenormals ftz;
      uint64_t n = 0;
      for (size_t i = r.begin(); i != r.end(); ++i) n += trace(rays[i]);
      total += n;
    });
  });
  const double t = since(start);
  *hits = total;
  return t;
}

int info(const std::string& path) {
  Loaded l = load(path);
  const v1::BuildReport& r = l.scene->report();
  std::printf("{\"width\": %d, \"height\": %d, \"triangles\": %llu, \"quads\": %llu, \"spheres\": %llu, "
              "\"radius\": %.9g, \"bvh_bytes\": %lld}\n",
              image_width(*l.scene), image_height(*l.scene), (unsigned long long)r.triangles(),
              (unsigned long long)r.quads(), (unsigned long long)r.spheres(), double(l.scene->radius()),
              (long long)r.bvh_bytes());
  return 0;
}

int throughput(const std::string& path, int threads, uint64_t spp, int repeats,
               const std::vector<std::pair<std::string, std::string>>& params) {
  Loaded l = load(path);
  const Scene& scene = *l.scene;
  auto renderer = Renderer::create(l.scene, integrator_from_params("pt", params));
  const v1::PathParams& pt = renderer->config().pt();

  bench::RecorderOptions ro;
  ro.max_depth = pt.max_depth();
  ro.rr_depth = pt.rr_depth();
  ro.split = pt.split();
  ro.seed = 12345;
  const bench::RecordedRays rays = bench::record_rays(scene, ro);

  const CeilingGeometry geometry(scene);
  const Bvh bvh(*l.device, geometry.arrays());

  // Check that the copy intersects like the renderer's own BVH.
  uint64_t mismatches = 0, checked = 0;
  for (size_t i = 0; i < rays.intersect.size(); i += 97, ++checked) {
    const auto& r = rays.intersect[i];
    SurfaceHit h;
    RayHit rh;
    const bool a = scene.intersect({r.o, r.d, r.t_far}, &h), b = bvh.intersect(r.o, r.d, r.t_far, &rh);
    if (a != b || (a && std::fabs(h.t - rh.t) > 1e-4f * std::max(1.0f, h.t))) ++mismatches;
  }

  std::vector<double> render_s, rays_per_s, paths_per_s, ceil_int_s, ceil_occ_s, ceil_rate;
  std::vector<double> rays_per_cpu_s, paths_per_cpu_s, ceil_rate_cpu, ceil_int_cpu, ceil_occ_cpu;
  uint64_t render_rays = 0, render_paths = 0, hits = 0;
  const double n_int = double(rays.intersect.size()), n_occ = double(rays.occluded.size());
  ImageOptions options;
  options.samples = spp;
  options.threads = threads;
  options.seed = 1;
  for (int rep = 0; rep < repeats; ++rep) {
    v1::RenderStats stats;
    // render_image(threads = 1) runs its tile loop in the caller's arena, which is
    // the whole machine unless the caller is in a smaller one: this arena makes
    // "1 thread" mean one thread (snell render --threads 1 uses every core).
    tbb::task_arena arena(threads);
    const auto [wall, cpu] = timed([&] { arena.execute([&] { render_image(*renderer, options, stats); }); });
    render_s.push_back(stats.seconds());
    rays_per_s.push_back(double(stats.rays()) / stats.seconds());
    paths_per_s.push_back(double(stats.camera_paths()) / stats.seconds());
    rays_per_cpu_s.push_back(double(stats.rays()) / (cpu / threads));
    paths_per_cpu_s.push_back(double(stats.camera_paths()) / (cpu / threads));
    render_rays = stats.rays();
    render_paths = stats.camera_paths();

    uint64_t h1 = 0, h2 = 0;
    double ti = 0, to = 0;
    const auto [iw, ic] = timed([&] {
      ti = replay(rays.intersect, threads, [&](const bench::RecordedRay& r) {
        RayHit rh;
        return bvh.intersect(r.o, r.d, r.t_far, &rh) ? 1 : 0;
      }, &h1);
    });
    const auto [ow, oc] = timed([&] {
      to = replay(rays.occluded, threads, [&](const bench::RecordedRay& r) {
        return bvh.occluded(r.o, r.d, r.t_far) ? 1 : 0;
      }, &h2);
    });
    hits = h1 + h2;
    ceil_int_s.push_back(ti);
    ceil_occ_s.push_back(to);
    ceil_int_cpu.push_back(ic / threads);
    ceil_occ_cpu.push_back(oc / threads);
    ceil_rate.push_back((n_int + n_occ) / (ti + to));
    ceil_rate_cpu.push_back((n_int + n_occ) / ((ic + oc) / threads));
  }
  std::printf("{\n  \"scene\": \"%s\", \"threads\": %d, \"spp\": %llu, \"repeats\": %d,\n", path.c_str(), threads,
              (unsigned long long)spp, repeats);
  std::printf("  \"params\": {\"max_depth\": %u, \"rr_depth\": %u, \"split\": %u},\n", pt.max_depth(), pt.rr_depth(),
              pt.split());
  std::printf("  \"renderer\": {\"seconds\": %s, \"rays\": %llu, \"camera_paths\": %llu, "
              "\"rays_per_second\": %.6g, \"paths_per_second\": %.6g, \"rays_per_cpu_second\": %.6g, "
              "\"paths_per_cpu_second\": %.6g, \"rays_per_path\": %.4f},\n",
              json_list(render_s).c_str(), (unsigned long long)render_rays, (unsigned long long)render_paths,
              median(rays_per_s), median(paths_per_s), median(rays_per_cpu_s), median(paths_per_cpu_s),
              double(render_rays) / double(render_paths));
  std::printf("  \"recorded\": {\"intersect\": %.0f, \"occluded\": %.0f, \"primary\": %llu, \"camera_paths\": %llu, "
              "\"rays_per_path\": %.4f, \"bvh_check\": {\"checked\": %llu, \"mismatches\": %llu}, \"hits\": %llu},\n",
              n_int, n_occ, (unsigned long long)rays.primary, (unsigned long long)rays.camera_paths,
              (n_int + n_occ) / double(rays.camera_paths), (unsigned long long)checked,
              (unsigned long long)mismatches, (unsigned long long)hits);
  std::printf("  \"ceiling\": {\"intersect_rays_per_second\": %.6g, \"occluded_rays_per_second\": %.6g, "
              "\"rays_per_second\": %.6g, \"rays_per_cpu_second\": %.6g, \"intersect_rays_per_cpu_second\": %.6g, "
              "\"occluded_rays_per_cpu_second\": %.6g, \"intersect_seconds\": %s, \"occluded_seconds\": %s},\n",
              n_int / median(ceil_int_s), n_occ / median(ceil_occ_s), median(ceil_rate), median(ceil_rate_cpu),
              n_int / median(ceil_int_cpu), n_occ / std::max(median(ceil_occ_cpu), 1e-9),
              json_list(ceil_int_s).c_str(), json_list(ceil_occ_s).c_str());
  std::printf("  \"fraction_of_ceiling\": %.4f, \"fraction_of_ceiling_cpu\": %.4f\n}\n",
              median(rays_per_s) / median(ceil_rate), median(rays_per_cpu_s) / median(ceil_rate_cpu));
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: snell-bench info SCENE | throughput SCENE [--threads T] [--spp N] [--repeats R] "
                         "[--param k=v]...\n");
    return 2;
  }
  const std::string command = argv[1], scene = argv[2];
  int threads = 1, repeats = 3;
  uint64_t spp = 4;
  std::vector<std::pair<std::string, std::string>> params;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--threads") threads = std::stoi(value);
    else if (flag == "--spp") spp = std::stoull(value);
    else if (flag == "--repeats") repeats = std::stoi(value);
    else if (flag == "--param") {
      const auto eq = value.find('=');
      params.emplace_back(value.substr(0, eq), value.substr(eq + 1));
    } else {
      std::fprintf(stderr, "snell-bench: unknown flag %s\n", flag.c_str());
      return 2;
    }
  }
  try {
    if (command == "info") return info(scene);
    if (command == "throughput") return throughput(scene, threads, spp, repeats, params);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "snell-bench: %s\n", e.what());
    return 2;
  }
  std::fprintf(stderr, "snell-bench: unknown command %s\n", command.c_str());
  return 2;
}
