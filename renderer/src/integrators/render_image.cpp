// The whole-image driver: every tile on all cores, the CLI's loop and the reference every
// distributed render is compared with.
#include <algorithm>
#include <chrono>
#include <mutex>

#include <tbb/parallel_for.h>

#include "integrators/common.h"
#include "snell/render.h"

namespace snell {

void accumulate_stats(v1::RenderStats& into, const v1::RenderStats& from) {
  into.set_camera_paths(into.camera_paths() + from.camera_paths());
  into.set_rays(into.rays() + from.rays());
  into.set_nonfinite_samples(into.nonfinite_samples() + from.nonfinite_samples());
  into.set_photons_emitted(into.photons_emitted() + from.photons_emitted());
  into.set_photons_stored(into.photons_stored() + from.photons_stored());
  into.set_photon_map_bytes(std::max(into.photon_map_bytes(), from.photon_map_bytes()));
  into.set_photon_build_seconds(into.photon_build_seconds() + from.photon_build_seconds());
  into.set_gather_seconds(into.gather_seconds() + from.gather_seconds());
  into.set_photon_maps_built(into.photon_maps_built() + from.photon_maps_built());
  into.set_path_state_bytes(std::max(into.path_state_bytes(), from.path_state_bytes()));
}

std::vector<Rect> image_tiles(int width, int height, int tile_size) {
  std::vector<Rect> tiles;
  for (int y = 0; y < height; y += tile_size)
    for (int x = 0; x < width; x += tile_size)
      tiles.push_back({x, y, std::min(tile_size, width - x), std::min(tile_size, height - y)});
  return tiles;
}

TileBuffer render_image(Renderer& renderer, const ImageOptions& options, v1::RenderStats& stats) {
  const auto start = std::chrono::steady_clock::now();
  const int width = image_width(renderer.scene()), height = image_height(renderer.scene());
  const std::vector<Rect> tiles = image_tiles(width, height, options.tile_size);
  TileBuffer image(Rect{0, 0, width, height});
  std::mutex mutex;
  ImageProgress progress;
  const bool pass_major = renderer.passes_span_image();
  const uint64_t rounds = pass_major ? options.samples : 1;
  progress.tiles_total = int(tiles.size() * rounds);

  // Each tile renders on one thread; tiles run in parallel.
  auto render_tile = [&](const Rect& rect, uint64_t first, uint64_t count) {
    TileBuffer tile(rect);
    v1::RenderStats local;
    renderer.render({rect, first, uint32_t(count), options.seed}, tile, local, 1, nullptr);
    std::lock_guard lock(mutex);
    image.merge(tile);
    accumulate_stats(stats, local);
    ++progress.tiles_done;
    progress.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (options.on_progress) options.on_progress(progress);
  };
  run_in_arena(options.threads, [&] {
    for (uint64_t round = 0; round < rounds; ++round) {
      if (pass_major) renderer.prepare(options.seed, round, 1, stats);
      tbb::parallel_for(size_t(0), tiles.size(), [&](size_t i) {
        if (pass_major) render_tile(tiles[i], round, 1);
        else render_tile(tiles[i], 0, options.samples);
      });
    }
  });

  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats.set_integrator(integrator_name(renderer.config()));
  stats.set_seconds(seconds);
  stats.set_samples(options.samples);
  stats.set_nonfinite_samples(image.nonfinite());
  stats.set_rays_per_second(seconds > 0 ? double(stats.rays()) / seconds : 0);
  *stats.mutable_build() = build_report(renderer.scene());
  return image;
}

}  // namespace snell
