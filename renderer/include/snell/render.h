// Rendering: an integrator bound to a scene renders a rectangle of the image
// for a range of sample units into a TileBuffer of double sums.
//
// A sample unit is one camera path per pixel for the path tracer and one
// progressive pass for the photon mapper. Every pixel's random numbers depend
// only on (seed, pixel, sample index), so the sums do not depend on how the
// image is cut into tiles, on the thread count or on the order of the tiles.
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "scene.pb.h"
#include "snell/error.h"
#include "snell/scene.h"
#include "snell/tile_buffer.h"

namespace snell {

// What to render: sample units [first, first + count) of every pixel in rect.
struct TileSpec {
  Rect rect;
  uint64_t first = 0;
  uint32_t count = 1;
  uint64_t seed = 0;
};

// The name of an integrator in an Integrator message: its oneof field's ("pt", "pm").
std::string integrator_name(const v1::Integrator& config);
// The registered integrators' names, "pt, pm".
std::string integrator_names();
// An integrator's facts from scene.proto (unit, pass_major, summary...); throws
// InputError("integrator", ...) for an unknown name.
const v1::IntegratorFacts& integrator_facts(const std::string& name);
// Parse "--param name=value" style settings into the message of `integrator`
// ("pt" or "pm"); throws InputError naming "params.<name>".
v1::Integrator integrator_from_params(const std::string& integrator,
                                      const std::vector<std::pair<std::string, std::string>>& params);
// Every registered integrator with its parameters, defaults and docs (for --help).
std::string describe_integrators();

// Where renderers keep what several render calls share (a pass's photon map),
// so that a host running many renderers bounds it in bytes together with its
// other caches. Implementations are thread-safe.
class SharedStore {
 public:
  virtual ~SharedStore() = default;
  // The value kept under key, or null; a hit counts as a use.
  virtual std::shared_ptr<const void> find(const std::string& key) = 0;
  // Keep value, which takes `bytes`, evicting what was used least recently.
  // Throws OverBudget when it cannot fit beside what is in use.
  virtual void put(const std::string& key, std::shared_ptr<const void> value, uint64_t bytes) = 0;
  virtual void erase(const std::string& key) = 0;
  // Bytes a new value may take now, once everything not in use is evicted.
  virtual uint64_t room() const = 0;
  // Bytes the store holds at most.
  virtual uint64_t capacity() const = 0;
};

// Something (a photon map, a scene) needs more memory than the host's budget
// has room for. `field` names the input that decides its size ("params.
// photons_per_pass"); when needed > capacity it can never fit this host.
class OverBudget : public std::runtime_error {
 public:
  OverBudget(std::string field, const std::string& message, uint64_t needed, uint64_t capacity)
      : std::runtime_error(field.empty() ? message : field + ": " + message),
        field_(std::move(field)), message_(message), needed_(needed), capacity_(capacity) {}
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }
  uint64_t needed() const { return needed_; }  // at least this many bytes
  uint64_t capacity() const { return capacity_; }
  bool ever_fits() const { return needed_ <= capacity_; }

 private:
  std::string field_, message_;
  uint64_t needed_, capacity_;
};

struct RendererOptions {
  // Where photon maps are kept between calls. Null: the renderer keeps the
  // last few passes' maps itself, unbounded in bytes (the CLI renders pass by pass).
  std::shared_ptr<SharedStore> store;
};

class Renderer {
 public:
  // Applies the parameters' defaults and checks them (InputError "params.<name>").
  static std::unique_ptr<Renderer> create(std::shared_ptr<const Scene> scene, const v1::Integrator& config,
                                          RendererOptions options = {});
  virtual ~Renderer() = default;

  // Render spec into out (which must cover spec.rect) on up to `threads`
  // threads (0: all). Adds the work done to stats. Stops early, leaving out
  // partial, when *cancel becomes true.
  virtual void render(const TileSpec& spec, TileBuffer& out, v1::RenderStats& stats, int threads = 0,
                      const std::atomic<bool>* cancel = nullptr) = 0;

  // The integrator's configuration with every default filled in.
  virtual const v1::Integrator& config() const = 0;
  // True when a sample unit is a pass over the whole image (photon mapping):
  // whole images are then rendered pass by pass rather than tile by tile.
  virtual bool passes_span_image() const { return false; }
  // Build what sample units [first, first + count) share across tiles (the
  // photon maps of those passes) with the threads of the calling arena, so
  // that tiles rendered one thread each afterwards find it ready. Stops early
  // when *cancel becomes true; throws OverBudget when the store has no room.
  virtual void prepare(uint64_t seed, uint64_t first, uint32_t count, v1::RenderStats& stats,
                       const std::atomic<bool>* cancel = nullptr) {}
  // The passes of `seed` whose shared state (photon map) this renderer holds
  // now, ascending: a scheduler gives their tiles to this host first.
  virtual std::vector<uint32_t> held_passes(uint64_t seed) const { return {}; }
  const Scene& scene() const { return *scene_; }

 protected:
  explicit Renderer(std::shared_ptr<const Scene> scene) : scene_(std::move(scene)) {}
  // Set by create() when the caller gave a store; read through store().
  void use_store(std::shared_ptr<SharedStore> store) { store_ = std::move(store); }
  SharedStore* store() const { return store_.get(); }
  std::shared_ptr<const Scene> scene_;

 private:
  std::shared_ptr<SharedStore> store_;
};

struct ImageProgress {
  int tiles_done = 0;
  int tiles_total = 0;
  double seconds = 0;
};

struct ImageOptions {
  uint64_t first = 0;     // the first sample unit: a progressive render continues where it stopped
  uint64_t samples = 16;  // sample units per pixel: spp for pt, passes for pm
  uint64_t seed = 0;
  int threads = 0;        // 0: all cores
  int tile_size = 32;
  std::function<void(const ImageProgress&)> on_progress;  // called after each tile, serialised
};

// Render the whole image, tiles in parallel; stats gets time, rays and rays/s.
TileBuffer render_image(Renderer& renderer, const ImageOptions& options, v1::RenderStats& stats);

// An open-ended render: at most options.samples units, stopping as soon as the
// error estimate reaches target_rel_error (sqrt of the relMSE estimate, from
// kMinTrustedSamples units on) or the time since `start` reaches
// time_budget_s (0: no such limit).
struct RenderBudget {
  double target_rel_error = 0;
  double time_budget_s = 0;
  std::chrono::steady_clock::time_point start = std::chrono::steady_clock::now();
};
// Below this many sample units the replicas' spread is not trusted to stop a
// render: a pixel whose rare paths (caustics) have not shown up yet looks
// converged (the service's MIN_UNITS_FOR_TARGET for pt is the same, measured).
inline constexpr uint64_t kMinTrustedSamples = 16;
struct BudgetResult {
  TileBuffer image;
  ErrorEstimate estimate;
  uint64_t samples = 0;  // units rendered
};
// Rounds of units over the whole image: each round at most doubles the units
// done, aims at the units the target needs (extrapolated at the convergence
// rate measured between rounds) and at what fits the time left (at the rate of
// the last round). The image is the one a fixed render of that many units gives.
BudgetResult render_to_budget(Renderer& renderer, const ImageOptions& options, const RenderBudget& budget,
                              v1::RenderStats& stats);
// The units of the next round (0: stop), given the units done, the estimate
// after them and after the previous round, and the time left and per unit.
struct RoundState {
  uint64_t done = 0, max = 0;
  double rel_mse = 0, previous_rel_mse = 0;
  uint64_t previous_done = 0;
  bool timed = false;                              // a time budget: seconds_left counts
  double seconds_left = 0, seconds_per_unit = 0;
  double target_rel_mse = 0;                       // 0: no target
};
uint64_t next_round(const RoundState& s);
// The last units of a time budget, the CLI's last round and the service's last
// pass alike (the coordinator's schedule.units_that_fit is this one, through the
// renderer's Python module): what fits in the time left, rounded to the nearest,
// so that the render ends within half a unit of the budget.
inline uint64_t units_that_fit(double seconds_left, double seconds_per_unit) {
  if (!(seconds_left > 0) || !(seconds_per_unit > 0)) return 0;
  return uint64_t(std::llround(std::min(seconds_left / seconds_per_unit, 1e18)));
}

// Add the counters of `from` to `into` (times add up, photon-map memory is the larger).
void accumulate_stats(v1::RenderStats& into, const v1::RenderStats& from);

// Cut an image into tiles, row by row.
std::vector<Rect> image_tiles(int width, int height, int tile_size);

}  // namespace snell
