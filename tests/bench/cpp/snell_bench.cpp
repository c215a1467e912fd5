// snell-bench: measurements that need the library's internals.
//
//   snell-bench info SCENE
//       JSON: image size, primitive counts, bounding radius (the photon mapper's
//       default radius is 2% of it).
//   snell-bench throughput SCENE [--threads T] [--spp N] [--repeats R] [--param k=v]...
//       The path tracer's rays/s and paths/s (render_image, as the CLI runs it)
//       and, in the same process and alternating with it: the one-path-at-a-
//       time reference loop on the same samples; the raw single-ray Embree
//       rate (Bvh::intersect / Bvh::occluded, thin wrappers of rtcIntersect1 /
//       rtcOccluded1) and the packet rate (Bvh::intersect_stream /
//       occluded_stream, the calls the renderer makes) on a BVH built the same
//       way over the same primitives, replaying the rays the renderer traced
//       (recorded through its own loop, ray_recorder.h), on the same number of
//       threads. Prints JSON.
//   snell-bench render SCENE --out OUT.exr [--threads T] [--spp N] [--seed S] [--tile-size K] [--param k=v]...
//       `snell render` of the path tracer, timed the way the peer part times
//       Mitsuba (process_time() around mi.render): the process's CPU seconds
//       around render_image alone, so that neither process start-up, scene
//       load and BVH build nor the EXR write (zip compression of the 7-channel
//       image, 20-40 ms of CPU at 256x256: more than a tenth of a 4-spp
//       render) count as rendering. Writes the image as the CLI does and
//       prints JSON: cpu_seconds, seconds (wall), camera_paths, rays and
//       write_cpu_seconds (the EXR write's CPU, which the timing leaves out).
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
#include "integrators/path.h"
#include "integrators/path_reference.h"
#include "ray_recorder.h"
#include "scene/scene.h"
#include "snell/image.h"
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

// Replay single rays on `threads` threads in chunks; returns the CPU seconds
// per thread and the hits seen (so nothing is optimised away).
template <typename F>
double replay_single(const std::vector<bench::RecordedRay>& rays, int threads, F&& trace, uint64_t* hits) {
  std::atomic<uint64_t> total{0};
  tbb::task_arena arena(threads);
  const auto [wall, cpu] = timed([&] {
    arena.execute([&] {
      tbb::parallel_for(tbb::blocked_range<size_t>(0, rays.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
        ScopedFlushDenormals ftz;
        uint64_t n = 0;
        for (size_t i = r.begin(); i != r.end(); ++i) n += trace(rays[i]);
        total += n;
      });
    });
  });
  *hits = total;
  return cpu / threads;
}

// The recorded streams as the renderer handed them to Embree, in the SoA
// arrays Bvh::intersect_stream / occluded_stream read.
struct PacketReplay {
  struct Stream {
    RayKind kind;
    size_t n;
    LaneArray<float> ox, oy, oz, dx, dy, dz, t_far;
    RayStream view() {
      return {ox.data(), oy.data(), oz.data(), dx.data(), dy.data(), dz.data(), t_far.data()};
    }
  };
  std::vector<std::unique_ptr<Stream>> streams;
  size_t longest = 0;

  explicit PacketReplay(const bench::RecordedRays& rays) {
    for (const bench::RecordedStream& r : rays.streams) {
      auto s = std::make_unique<Stream>();
      s->kind = r.kind;
      s->n = r.count;
      for (LaneArray<float>* a : {&s->ox, &s->oy, &s->oz, &s->dx, &s->dy, &s->dz, &s->t_far}) a->reset(r.count);
      const auto& from = r.kind == RayKind::Closest ? rays.intersect : rays.occluded;
      for (size_t i = 0; i < r.count; ++i) {
        const bench::RecordedRay& ray = from[r.first + i];
        s->ox[i] = ray.o.x, s->oy[i] = ray.o.y, s->oz[i] = ray.o.z;
        s->dx[i] = ray.d.x, s->dy[i] = ray.d.y, s->dz[i] = ray.d.z;
        s->t_far[i] = ray.t_far;
      }
      longest = std::max(longest, r.count);
      streams.push_back(std::move(s));
    }
  }
  // CPU seconds per thread for every stream of `kind`, streams spread over
  // threads, with Embree's coherent or incoherent packet traversal (the
  // renderer measures both and uses the faster: RayQueue's TraversalChoice).
  double run(const Bvh& bvh, RayKind kind, int threads, bool coherent, uint64_t* hits) {
    std::atomic<uint64_t> total{0};
    tbb::task_arena arena(threads);
    const auto [wall, cpu] = timed([&] {
      arena.execute([&] {
        tbb::parallel_for(tbb::blocked_range<size_t>(0, streams.size(), 16), [&](const tbb::blocked_range<size_t>& r) {
          ScopedFlushDenormals ftz;
          LaneArray<uint32_t> prim(longest);
          LaneArray<uint8_t> type(longest), blocked(longest);
          LaneArray<float> t(longest);
          uint64_t n = 0;
          for (size_t i = r.begin(); i != r.end(); ++i) {
            Stream& s = *streams[i];
            if (s.kind != kind) continue;
            if (kind == RayKind::Closest) {
              bvh.intersect_stream(s.view(), s.n, {prim.data(), type.data(), t.data()}, coherent);
              for (size_t k = 0; k < s.n; ++k) n += prim[k] != kNoHit;
            } else {
              bvh.occluded_stream(s.view(), s.n, blocked.data(), coherent);
              for (size_t k = 0; k < s.n; ++k) n += blocked[k];
            }
          }
          total += n;
        });
      });
    });
    *hits = total;
    return cpu / threads;
  }
};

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

// Every rate is per CPU second of the process divided by its threads (the rate
// on dedicated cores): the machine is shared, and wall time counts the time
// other processes hold the cores.
int throughput(const std::string& path, int threads, uint64_t spp, int repeats,
               const std::vector<std::pair<std::string, std::string>>& params) {
  Loaded l = load(path);
  const Scene& scene = *l.scene;
  auto renderer = Renderer::create(l.scene, integrator_from_params("pt", params));
  const v1::PathParams& pt = renderer->config().pt();

  bench::RecorderOptions ro;
  ro.seed = 12345;
  const bench::RecordedRays rays = bench::record_rays(l.scene, renderer->config(), ro);
  PacketReplay packets(rays);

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

  std::vector<double> render_cpu, ref_cpu, ceil_int, ceil_occ, packet_int, packet_occ;
  uint64_t render_rays = 0, render_paths = 0, ref_rays = 0, hits = 0, path_state_bytes = 0;
  const double n_int = double(rays.intersect.size()), n_occ = double(rays.occluded.size());
  ImageOptions options;
  options.samples = spp;
  options.threads = threads;
  options.seed = 1;
  const ReferencePathTracer reference(scene, path_settings(renderer->config()));
  const int w = image_width(scene), h = image_height(scene);
  for (int rep = 0; rep < repeats; ++rep) {
    // The renderer as the CLI runs it. render_image(threads = 1) runs its tile
    // loop in the caller's arena, which is the whole machine unless the caller
    // is in a smaller one: this arena makes "1 thread" mean one thread.
    v1::RenderStats stats;
    tbb::task_arena arena(threads);
    const auto [wall, cpu] = timed([&] { arena.execute([&] { render_image(*renderer, options, stats); }); });
    render_cpu.push_back(cpu / threads);
    render_rays = stats.rays();
    render_paths = stats.camera_paths();
    path_state_bytes = stats.path_state_bytes();

    // The one-path-at-a-time reference loop on the same samples: what the
    // renderer was before it was batched.
    const auto [rwall, rcpu] = timed([&] {
      TileBuffer image({0, 0, w, h});
      Counters counters;
      reference.render({{0, 0, w, h}, 0, uint32_t(spp), 1}, image, threads, counters);
      ref_rays = counters.rays;
    });
    ref_cpu.push_back(rcpu / threads);

    uint64_t h1 = 0, h2 = 0, h3 = 0, h4 = 0;
    ceil_int.push_back(replay_single(rays.intersect, threads, [&](const bench::RecordedRay& r) {
      RayHit rh;
      return bvh.intersect(r.o, r.d, r.t_far, &rh) ? 1 : 0;
    }, &h1));
    ceil_occ.push_back(replay_single(rays.occluded, threads, [&](const bench::RecordedRay& r) {
      return bvh.occluded(r.o, r.d, r.t_far) ? 1 : 0;
    }, &h2));
    // The packet ceiling: the faster traversal for each kind of ray.
    uint64_t h5 = 0, h6 = 0;
    packet_int.push_back(std::min(packets.run(bvh, RayKind::Closest, threads, true, &h3),
                                  packets.run(bvh, RayKind::Closest, threads, false, &h5)));
    packet_occ.push_back(std::min(packets.run(bvh, RayKind::Shadow, threads, true, &h4),
                                  packets.run(bvh, RayKind::Shadow, threads, false, &h6)));
    hits = h1 + h2;
    // The packet calls must find what single rays find.
    if (h3 != h1 || h5 != h1 || h4 != h2 || h6 != h2) ++mismatches;
  }
  const double renderer_rate = double(render_rays) / median(render_cpu);
  const double single_rate = (n_int + n_occ) / (median(ceil_int) + median(ceil_occ));
  const double packet_rate = (n_int + n_occ) / (median(packet_int) + median(packet_occ));
  std::printf("{\n  \"scene\": \"%s\", \"threads\": %d, \"spp\": %llu, \"repeats\": %d,\n", path.c_str(), threads,
              (unsigned long long)spp, repeats);
  std::printf("  \"params\": {\"max_depth\": %u, \"rr_depth\": %u, \"split\": %u},\n", pt.max_depth(), pt.rr_depth(),
              pt.split());
  std::printf("  \"renderer\": {\"cpu_seconds\": %s, \"rays\": %llu, \"camera_paths\": %llu, "
              "\"rays_per_cpu_second\": %.6g, \"paths_per_cpu_second\": %.6g, \"rays_per_path\": %.4f, "
              "\"path_state_bytes\": %llu, \"packet_width\": %d},\n",
              json_list(render_cpu).c_str(), (unsigned long long)render_rays, (unsigned long long)render_paths,
              renderer_rate, double(render_paths) / median(render_cpu), double(render_rays) / double(render_paths),
              (unsigned long long)path_state_bytes, scene.bvh().packet_width());
  std::printf("  \"reference_loop\": {\"cpu_seconds\": %s, \"rays\": %llu, \"rays_per_cpu_second\": %.6g},\n",
              json_list(ref_cpu).c_str(), (unsigned long long)ref_rays, double(ref_rays) / median(ref_cpu));
  std::printf("  \"recorded\": {\"intersect\": %.0f, \"occluded\": %.0f, \"streams\": %zu, \"camera_paths\": %llu, "
              "\"rays_per_path\": %.4f, \"bvh_check\": {\"checked\": %llu, \"mismatches\": %llu}, \"hits\": %llu},\n",
              n_int, n_occ, rays.streams.size(), (unsigned long long)rays.camera_paths,
              (n_int + n_occ) / double(rays.camera_paths), (unsigned long long)checked,
              (unsigned long long)mismatches, (unsigned long long)hits);
  std::printf("  \"ceiling\": {\"rays_per_cpu_second\": %.6g, \"intersect_rays_per_cpu_second\": %.6g, "
              "\"occluded_rays_per_cpu_second\": %.6g, \"intersect_cpu_seconds\": %s, \"occluded_cpu_seconds\": %s},\n",
              single_rate, n_int / median(ceil_int), n_occ / std::max(median(ceil_occ), 1e-9),
              json_list(ceil_int).c_str(), json_list(ceil_occ).c_str());
  std::printf("  \"packet_ceiling\": {\"rays_per_cpu_second\": %.6g, \"intersect_rays_per_cpu_second\": %.6g, "
              "\"occluded_rays_per_cpu_second\": %.6g},\n",
              packet_rate, n_int / median(packet_int), n_occ / std::max(median(packet_occ), 1e-9));
  std::printf("  \"fraction_of_ceiling\": %.4f, \"fraction_of_packet_ceiling\": %.4f, "
              "\"speedup_over_reference_loop\": %.4f\n}\n",
              renderer_rate / single_rate, renderer_rate / packet_rate, median(ref_cpu) / median(render_cpu));
  return 0;
}

int render(const std::string& path, const std::string& out, int threads, uint64_t spp, uint64_t seed, int tile_size,
           const std::vector<std::pair<std::string, std::string>>& params) {
  check_output_path(out);
  Loaded l = load(path);
  auto renderer = Renderer::create(l.scene, integrator_from_params("pt", params));
  ImageOptions options;
  options.samples = spp;
  options.seed = seed;
  options.threads = threads;
  options.tile_size = tile_size;
  v1::RenderStats stats;
  TileBuffer image;
  const auto [wall, cpu] = timed([&] { image = render_image(*renderer, options, stats); });
  const auto [write_wall, write_cpu] = timed([&] { write_image(out, image); });
  std::printf("{\"cpu_seconds\": %.9g, \"seconds\": %.9g, \"camera_paths\": %llu, \"rays\": %llu, "
              "\"path_state_bytes\": %llu, \"write_cpu_seconds\": %.9g}\n",
              cpu, wall, (unsigned long long)stats.camera_paths(), (unsigned long long)stats.rays(),
              (unsigned long long)stats.path_state_bytes(), write_cpu);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: snell-bench info SCENE | throughput SCENE [--threads T] [--spp N] [--repeats R] "
                         "[--param k=v]... | render SCENE --out OUT.exr [--threads T] [--spp N] [--seed S] "
                         "[--tile-size K] [--param k=v]...\n");
    return 2;
  }
  const std::string command = argv[1], scene = argv[2];
  int threads = 1, repeats = 3, tile_size = 32;
  uint64_t spp = 4, seed = 0;
  std::string out;
  std::vector<std::pair<std::string, std::string>> params;
  for (int i = 3; i + 1 < argc; i += 2) {
    const std::string flag = argv[i], value = argv[i + 1];
    if (flag == "--threads") threads = std::stoi(value);
    else if (flag == "--spp") spp = std::stoull(value);
    else if (flag == "--repeats") repeats = std::stoi(value);
    else if (flag == "--seed") seed = std::stoull(value);
    else if (flag == "--tile-size") tile_size = std::stoi(value);
    else if (flag == "--out") out = value;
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
    if (command == "render") return render(scene, out, threads, spp, seed, tile_size, params);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "snell-bench: %s\n", e.what());
    return 2;
  }
  std::fprintf(stderr, "snell-bench: unknown command %s\n", command.c_str());
  return 2;
}
