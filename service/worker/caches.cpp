#include "caches.h"

#include <openssl/evp.h>

#include <stdexcept>

#include "log.h"
#include "memory.h"

namespace snell::worker {
namespace {

constexpr size_t kRendersRemembered = 8;  // per renderer, for the photon maps it reports

std::string blob_key(const std::string& sha256) { return "blob/" + sha256; }
std::string scene_key(const std::string& scene_id) { return "scene/" + scene_id; }

// Give an OverBudget from the cache the field that decides the size.
[[noreturn]] void over_budget(const OverBudget& e, const std::string& field, const std::string& what) {
  throw OverBudget(field, what + " " + e.message(), e.needed(), e.capacity());
}

}  // namespace

Caches::Caches(Source& source, uint64_t budget_bytes, double max_build_s)
    : source_(source),
      max_build_s_(max_build_s),
      device_(make_device()),
      memory_(std::make_shared<MemoryCache>(budget_bytes)) {}

Caches::~Caches() { memory_->clear(); }

std::optional<Prepared> Caches::prepare(const v1::TileTask& task, const std::atomic<bool>& cancel) {
  std::shared_ptr<SceneEntry> entry = scene_entry(task, cancel);
  if (!entry) return std::nullopt;
  const std::string config = task.integrator().SerializeAsString();
  std::lock_guard lock(entry->mutex);
  SceneEntry::Use& use = entry->renderers[config];
  if (!use.renderer) {
    try {
      use.renderer = Renderer::create(entry->scene, task.integrator(), {memory_});
    } catch (...) {
      entry->renderers.erase(config);
      throw;
    }
  }
  use.renders[{task.job_id(), task.render_name()}] = task.seed();
  while (use.renders.size() > kRendersRemembered) use.renders.erase(use.renders.begin());
  return Prepared{entry, use.renderer};
}

std::shared_ptr<SceneEntry> Caches::scene_entry(const v1::TileTask& task, const std::atomic<bool>& cancel) {
  if (auto entry = memory_->get<SceneEntry>(scene_key(task.scene_id()))) return entry;
  v1::GetSceneReply reply = source_.scene(task);
  auto blobs = fetch_blobs(reply, task, cancel);  // every mesh travels once, before the build needs it
  if (!blobs || cancel) return nullptr;
  v1::Scene& description = *reply.mutable_scene();
  // The coordinator checked the scene too, but the renderer's rules are the authority.
  apply_defaults_and_validate(description);
  const MeshReader reader = [&](const v1::Mesh& mesh, const std::string& field) -> std::string {
    // A worker reads meshes only from the coordinator's content store, never from its own disk.
    auto it = blobs->find(mesh.blob());
    if (mesh.blob().empty() || it == blobs->end())
      throw InputError(field + ".file", "a worker reads meshes only from uploaded blobs, not from files");
    return *it->second;
  };
  auto entry = std::make_shared<SceneEntry>();
  BuildOptions options;
  options.cancel = &cancel;
  options.max_bytes = std::max<uint64_t>(memory_->room(), 1);  // what can be freed beside its meshes (0: no limit)
  options.max_seconds = max_build_s_;
  try {
    entry->scene = build_scene(device_, description, reader, options);
  } catch (const BuildAborted& e) {
    if (e.reason() == BuildAborted::Reason::kCancelled) return nullptr;
    throw;
  }
  const auto& report = build_report(*entry->scene);
  const uint64_t bytes = report.bvh_bytes() + report.scene_bytes();
  log("built scene ", task.scene_id().substr(0, 12), ": ", report.triangles(), " triangles, ", report.shapes(),
      " shapes, ", megabytes(bytes), ", load ", report.load_seconds(), " s, build ", report.build_seconds(), " s");
  blobs.reset();  // no longer in use: they stay cached while there is room
  try {
    memory_->put(scene_key(task.scene_id()), entry, bytes);
  } catch (const OverBudget& e) {
    over_budget(e, "shapes", "the built scene");
  }
  std::lock_guard lock(mutex_);
  std::erase_if(scenes_, [](const auto& s) { return s.second.expired(); });
  scenes_[task.scene_id()] = entry;
  return entry;
}

std::optional<std::map<std::string, std::shared_ptr<const std::string>>> Caches::fetch_blobs(
    const v1::GetSceneReply& reply, const v1::TileTask& task, const std::atomic<bool>& cancel) {
  std::map<std::string, std::shared_ptr<const std::string>> blobs;
  for (const auto& sha : reply.blobs()) {
    if (cancel) return std::nullopt;
    blobs[sha] = blob(sha, blob_field(reply.scene(), sha), task, cancel);
  }
  return blobs;
}

std::shared_ptr<const std::string> Caches::blob(const std::string& sha256, const std::string& field,
                                                const v1::TileTask& task, const std::atomic<bool>& cancel) {
  if (auto b = memory_->get<const std::string>(blob_key(sha256))) return b;
  std::shared_ptr<const std::string> data;
  try {
    data = std::make_shared<const std::string>(source_.blob(sha256, task, memory_->room(), cancel));
    if (cancel) return data;  // possibly partial: not kept, and the task ends
    if (sha256_hex(*data) != sha256)
      throw std::runtime_error("blob " + sha256 + " arrived corrupted (its sha256 differs)");
    memory_->put(blob_key(sha256), data, data->size());
  } catch (const OverBudget& e) {
    over_budget(e, field, "the mesh");
  }
  log("fetched blob ", sha256.substr(0, 12), " (", data->size(), " bytes)");
  return data;
}

std::vector<HeldPass> Caches::held_passes() {
  std::vector<std::shared_ptr<SceneEntry>> entries;
  {
    std::lock_guard lock(mutex_);
    for (const auto& [id, weak] : scenes_)
      if (auto e = weak.lock()) entries.push_back(std::move(e));
  }
  std::vector<HeldPass> held;
  for (const auto& entry : entries) {
    std::lock_guard lock(entry->mutex);
    for (const auto& [config, use] : entry->renderers)
      for (const auto& [render, seed] : use.renders)
        for (uint32_t pass : use.renderer->held_passes(seed)) held.push_back({render.first, render.second, pass});
  }
  return held;
}

std::string blob_field(const v1::Scene& scene, const std::string& sha256) {
  for (int i = 0; i < scene.shapes_size(); ++i)
    if (scene.shapes(i).has_mesh() && scene.shapes(i).mesh().blob() == sha256)
      return "shapes[" + std::to_string(i) + "].mesh.file";
  return "shapes";
}

std::string sha256_hex(const std::string& data) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (!EVP_Digest(data.data(), data.size(), digest, &length, EVP_sha256(), nullptr))
    throw std::runtime_error("SHA-256 failed");
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned int i = 0; i < length; ++i) {
    out += hex[digest[i] >> 4];
    out += hex[digest[i] & 15];
  }
  return out;
}

}  // namespace snell::worker
