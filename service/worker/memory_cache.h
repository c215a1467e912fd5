// One least-recently-used cache over everything a worker keeps between tasks
// (mesh blobs, built scenes with their renderers, photon maps), bounded by
// bytes. A value still held outside the cache (in use by the task at hand) is
// never evicted and counts against the budget, so the bytes the cache holds,
// in use or not, never exceed its capacity.
#pragma once

#include <cstdint>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>
#include <vector>

#include "snell/render.h"

namespace snell::worker {

class MemoryCache final : public SharedStore {
 public:
  explicit MemoryCache(uint64_t capacity_bytes);

  std::shared_ptr<const void> find(const std::string& key) override;
  // Throws OverBudget (no field) when bytes exceed room().
  void put(const std::string& key, std::shared_ptr<const void> value, uint64_t bytes) override;
  void erase(const std::string& key) override;
  uint64_t room() const override;
  uint64_t capacity() const override { return capacity_; }

  // Typed access for the worker's own entries.
  template <typename T>
  std::shared_ptr<T> get(const std::string& key) {
    return std::const_pointer_cast<T>(std::static_pointer_cast<const T>(find(key)));
  }
  uint64_t bytes() const;
  // Drop every entry (values held elsewhere live on with their holders).
  void clear();
  // Keys, most recently used first.
  std::vector<std::string> keys() const;

 private:
  struct Entry {
    std::string key;
    std::shared_ptr<const void> value;
    uint64_t bytes;
    bool in_use() const { return value.use_count() > 1; }
  };
  using Order = std::list<Entry>;
  uint64_t in_use_bytes() const;  // mutex_ held

  const uint64_t capacity_;
  mutable std::mutex mutex_;
  Order order_;  // most recently used first; guarded by mutex_
  std::unordered_map<std::string, Order::iterator> index_;
  uint64_t bytes_ = 0;
};

}  // namespace snell::worker
