// What the worker keeps between tasks, so that consecutive tiles of a job cost
// only their rendering: mesh blobs by sha256 (fetched once, hash-checked),
// built scenes with their renderers, and the renderers' photon maps, all in
// one MemoryCache bounded by the worker's memory budget.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "memory_cache.h"
#include "queue.pb.h"
#include "snell/render.h"
#include "snell/scene.h"

namespace snell::worker {

// Where the caches get what they miss: the coordinator, through the lease of
// the task that needs it (or a test's own).
class Source {
 public:
  virtual ~Source() = default;
  virtual v1::GetSceneReply scene(const v1::TileTask& task) = 0;
  // Throws OverBudget (no field) when the blob is larger than max_bytes.
  virtual std::string blob(const std::string& sha256, const v1::TileTask& task, uint64_t max_bytes,
                           const std::atomic<bool>& cancel) = 0;
};

// A render of a job, and a pass of it whose photon map the worker holds.
struct HeldPass {
  std::string job_id, render_name;
  uint32_t pass = 0;
};

// A built scene and the renderers made for it, one per integrator
// configuration. Evicting it from the cache drops its renderers and maps.
struct SceneEntry {
  std::shared_ptr<const Scene> scene;
  std::mutex mutex;
  struct Use {
    std::shared_ptr<Renderer> renderer;
    std::map<std::pair<std::string, std::string>, uint64_t> renders;  // (job, render) -> seed; recent few
  };
  std::map<std::string, Use> renderers;  // by integrator configuration; guarded by mutex
};

// What a task renders with. Holding it keeps its scene and renderer in use, so
// the cache cannot evict them meanwhile.
struct Prepared {
  std::shared_ptr<SceneEntry> scene;
  std::shared_ptr<Renderer> renderer;
};

class Caches {
 public:
  // max_build_s bounds one scene build (0: no limit).
  Caches(Source& source, uint64_t budget_bytes, double max_build_s = 0);
  ~Caches();  // renderers hold the cache as their store: break the cycle

  // The renderer for a task's scene and integrator: from the cache, or
  // fetched, validated, built and created. Nullopt when cancel was set on the
  // way (the scene build stops on it too). Throws InputError when the renderer
  // rejects the scene or parameters, OverBudget (with the field) when the
  // scene cannot fit the budget, BuildAborted when its build outgrows the
  // budget or max_build_s.
  std::optional<Prepared> prepare(const v1::TileTask& task, const std::atomic<bool>& cancel);
  // Every pass whose photon map is held now, for pass affinity.
  std::vector<HeldPass> held_passes();
  MemoryCache& memory() { return *memory_; }

 private:
  std::shared_ptr<SceneEntry> scene_entry(const v1::TileTask& task, const std::atomic<bool>& cancel);
  // The blobs a scene needs, fetched and held (in use) until the build is done.
  std::optional<std::map<std::string, std::shared_ptr<const std::string>>> fetch_blobs(
      const v1::GetSceneReply& reply, const v1::TileTask& task, const std::atomic<bool>& cancel);
  std::shared_ptr<const std::string> blob(const std::string& sha256, const std::string& field,
                                          const v1::TileTask& task, const std::atomic<bool>& cancel);

  Source& source_;
  const double max_build_s_;
  std::shared_ptr<Device> device_;
  std::shared_ptr<MemoryCache> memory_;
  std::mutex mutex_;
  std::map<std::string, std::weak_ptr<SceneEntry>> scenes_;  // to list held passes; guarded by mutex_
};

// Lowercase hex SHA-256 of bytes.
std::string sha256_hex(const std::string& data);
// The field path of the mesh that needs blob sha256 ("shapes[2].mesh.file").
std::string blob_field(const v1::Scene& scene, const std::string& sha256);

}  // namespace snell::worker
