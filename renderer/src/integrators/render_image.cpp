// The whole-image driver: every tile on all cores, the CLI's loop and the reference every
// distributed render is compared with.
#include <algorithm>
#include <chrono>
#include <cmath>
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
      const uint64_t pass = options.first + round;
      if (pass_major) renderer.prepare(options.seed, pass, 1, stats);
      tbb::parallel_for(size_t(0), tiles.size(), [&](size_t i) {
        if (pass_major) render_tile(tiles[i], pass, 1);
        else render_tile(tiles[i], options.first, options.samples);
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

uint64_t next_round(const RoundState& s) {
  if (s.done >= s.max) return 0;
  const bool trusted = s.done >= kMinTrustedSamples;
  if (s.target_rel_mse > 0 && trusted && s.rel_mse <= s.target_rel_mse) return 0;
  // Double until the estimate is trusted; then aim at the target.
  uint64_t units = std::max<uint64_t>(s.done, 1);
  if (!trusted) units = std::max<uint64_t>(1, std::min(units, kMinTrustedSamples - s.done));
  if (s.target_rel_mse > 0 && trusted && s.rel_mse > 0) {
    // relMSE ~ n^-a: a = 1 for independent samples, up to 2 and beyond for
    // smooth integrands under QMC. Measured between rounds and kept in [1, 2],
    // so the next round neither stalls nor flies far past the target.
    double a = 1;
    if (s.previous_done > 0 && s.previous_rel_mse > s.rel_mse && s.done > s.previous_done)
      a = std::clamp(std::log(s.previous_rel_mse / s.rel_mse) / std::log(double(s.done) / double(s.previous_done)),
                     1.0, 2.0);
    const double needed = double(s.done) * std::pow(s.rel_mse / s.target_rel_mse, 1 / a);
    const uint64_t need = uint64_t(std::ceil(std::min(needed, 1e18)));
    units = std::min<uint64_t>(units, need > s.done ? need - s.done : 1);
  }
  if (s.timed) {
    if (s.seconds_per_unit <= 0) return std::min<uint64_t>(units, s.max - s.done);
    // Half the time left while that is several units, so that the rounds close
    // in on the budget, each at the rate the round before measured: on a shared
    // machine a rate from long ago overran by a whole round. The last round is
    // what fits, to the nearest unit (units_that_fit, the service's rule too).
    const double fit = s.seconds_left / s.seconds_per_unit;
    const uint64_t last = fit >= 4 ? uint64_t(fit / 2) : units_that_fit(s.seconds_left, s.seconds_per_unit);
    if (last == 0) return 0;
    units = std::min<uint64_t>(units, last);
  }
  return std::min<uint64_t>(units, s.max - s.done);
}

BudgetResult render_to_budget(Renderer& renderer, const ImageOptions& options, const RenderBudget& budget,
                              v1::RenderStats& stats) {
  const int width = image_width(renderer.scene()), height = image_height(renderer.scene());
  BudgetResult out{TileBuffer(Rect{0, 0, width, height}), {}, 0};
  RoundState state;
  state.max = options.samples;
  state.target_rel_mse = budget.target_rel_error * budget.target_rel_error;
  state.timed = budget.time_budget_s > 0;
  auto seconds_left = [&] {
    return budget.time_budget_s - std::chrono::duration<double>(std::chrono::steady_clock::now() - budget.start).count();
  };
  state.seconds_left = seconds_left();
  double seconds = 0;
  for (uint64_t units = next_round(state); units > 0; units = next_round(state)) {
    ImageOptions round = options;
    round.first = state.done;
    round.samples = units;
    v1::RenderStats part;
    out.image.merge(render_image(renderer, round, part));
    accumulate_stats(stats, part);
    seconds += part.seconds();
    state.previous_done = state.done;
    state.previous_rel_mse = state.rel_mse;
    state.done += units;
    out.estimate = error_estimate(out.image);
    state.rel_mse = out.estimate.rel_mse;
    state.seconds_per_unit = part.seconds() / double(units);
    state.seconds_left = seconds_left();
  }
  out.samples = state.done;
  stats.set_integrator(integrator_name(renderer.config()));
  stats.set_seconds(seconds);
  stats.set_samples(state.done);
  stats.set_nonfinite_samples(out.image.nonfinite());
  stats.set_rays_per_second(seconds > 0 ? double(stats.rays()) / seconds : 0);
  *stats.mutable_build() = build_report(renderer.scene());
  return out;
}

}  // namespace snell
