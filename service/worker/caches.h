// What the worker keeps between tasks, so that consecutive tiles of a job cost
// only their rendering: scene descriptions by id, mesh blobs by sha256 (fetched
// once, hash-checked), built scenes and renderers (LRU). A photon-mapping
// Renderer keeps its photon map per pass, so it is cached like the others.
#pragma once

#include <list>
#include <map>
#include <memory>
#include <string>

#include "client.h"
#include "snell/render.h"
#include "snell/scene.h"

namespace snell::worker {

// A small least-recently-used map; evicts beyond `capacity` entries.
template <typename Value>
class Lru {
 public:
  explicit Lru(size_t capacity) : capacity_(capacity) {}
  Value* find(const std::string& key) {
    auto it = index_.find(key);
    if (it == index_.end()) return nullptr;
    order_.splice(order_.begin(), order_, it->second);
    return &it->second->second;
  }
  Value& put(const std::string& key, Value value) {
    if (auto* v = find(key)) return *v = std::move(value);
    order_.emplace_front(key, std::move(value));
    index_[key] = order_.begin();
    while (order_.size() > capacity_) {
      index_.erase(order_.back().first);
      order_.pop_back();
    }
    return order_.front().second;
  }

 private:
  size_t capacity_;
  std::list<std::pair<std::string, Value>> order_;
  std::map<std::string, typename std::list<std::pair<std::string, Value>>::iterator> index_;
};

class Caches {
 public:
  explicit Caches(Client& client);

  // The renderer for a task's scene and integrator: from the cache, or fetched,
  // validated, built and created. Throws InputError when the renderer rejects
  // the scene or the parameters.
  Renderer& renderer_for(const v1::TileTask& task);

 private:
  std::shared_ptr<const Scene> built_scene(const std::string& scene_id);
  v1::Scene fetch_scene(const std::string& scene_id);
  const std::string& blob(const std::string& sha256);
  MeshReader blob_reader();

  Client& client_;
  std::shared_ptr<Device> device_;
  Lru<std::shared_ptr<std::string>> blobs_{64};
  Lru<std::shared_ptr<const Scene>> scenes_{4};
  Lru<std::shared_ptr<Renderer>> renderers_{8};
};

// Lowercase hex SHA-256 of bytes.
std::string sha256_hex(const std::string& data);

}  // namespace snell::worker
