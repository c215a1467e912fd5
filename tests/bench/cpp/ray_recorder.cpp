#include "ray_recorder.h"

#include "integrators/path.h"

namespace snell::bench {
namespace {

class Recorder final : public RayLog {
 public:
  explicit Recorder(RecordedRays& out) : out_(out) {}
  void record(RayKind kind, const RayStream& s, size_t n) override {
    std::vector<RecordedRay>& to = kind == RayKind::Closest ? out_.intersect : out_.occluded;
    out_.streams.push_back({kind, to.size(), n});
    for (size_t i = 0; i < n; ++i) to.push_back({{s.ox[i], s.oy[i], s.oz[i]}, {s.dx[i], s.dy[i], s.dz[i]}, s.t_far[i]});
  }

 private:
  RecordedRays& out_;
};

}  // namespace

RecordedRays record_rays(const std::shared_ptr<const Scene>& scene, const v1::Integrator& config,
                         const RecorderOptions& options) {
  RecordedRays out;
  Recorder recorder(out);
  BatchOptions batch;
  batch.log = &recorder;
  PathTracer tracer(scene, config, batch);
  v1::RenderStats stats;
  // Tile by tile, as render_image and the workers run it.
  for (const Rect& tile : image_tiles(image_width(*scene), image_height(*scene), options.tile_size)) {
    TileBuffer image(tile);
    tracer.render({tile, 0, options.spp, options.seed}, image, stats, 1, nullptr);
  }
  out.camera_paths = stats.camera_paths();
  out.rays = stats.rays();
  return out;
}

}  // namespace snell::bench
