#include "memory_cache.h"

#include "memory.h"

namespace snell::worker {

MemoryCache::MemoryCache(uint64_t capacity_bytes) : capacity_(capacity_bytes) {}

std::shared_ptr<const void> MemoryCache::find(const std::string& key) {
  std::lock_guard lock(mutex_);
  auto it = index_.find(key);
  if (it == index_.end()) return nullptr;
  order_.splice(order_.begin(), order_, it->second);
  return it->second->value;
}

uint64_t MemoryCache::in_use_bytes() const {
  uint64_t used = 0;
  for (const Entry& e : order_)
    if (e.in_use()) used += e.bytes;
  return used;
}

uint64_t MemoryCache::room() const {
  std::lock_guard lock(mutex_);
  return capacity_ - in_use_bytes();
}

void MemoryCache::put(const std::string& key, std::shared_ptr<const void> value, uint64_t bytes) {
  // Values leave the cache after the lock is released: destroying one (a scene
  // with its renderers) may call back into the cache to erase photon maps.
  std::vector<std::shared_ptr<const void>> evicted;
  std::lock_guard lock(mutex_);
  if (auto it = index_.find(key); it != index_.end()) {
    bytes_ -= it->second->bytes;
    evicted.push_back(std::move(it->second->value));
    order_.erase(it->second);
    index_.erase(it);
  }
  const uint64_t room = capacity_ - in_use_bytes();
  if (bytes > room)
    throw OverBudget("", "needs " + megabytes(bytes) + ", and the worker's memory budget of " + megabytes(capacity_) +
                             " has room for " + megabytes(room) + " beside what is in use",
                     bytes, capacity_);
  // Oldest first, skipping what is in use: room() guarantees enough can go.
  for (auto it = order_.end(); bytes_ + bytes > capacity_ && it != order_.begin();) {
    --it;
    if (it->in_use()) continue;
    bytes_ -= it->bytes;
    evicted.push_back(std::move(it->value));
    index_.erase(it->key);
    it = order_.erase(it);
  }
  order_.push_front({key, std::move(value), bytes});
  index_[key] = order_.begin();
  bytes_ += bytes;
}

void MemoryCache::erase(const std::string& key) {
  std::shared_ptr<const void> value;  // released after the lock
  std::lock_guard lock(mutex_);
  auto it = index_.find(key);
  if (it == index_.end()) return;
  bytes_ -= it->second->bytes;
  value = std::move(it->second->value);
  order_.erase(it->second);
  index_.erase(it);
}

void MemoryCache::clear() {
  Order gone;  // released after the lock
  std::lock_guard lock(mutex_);
  gone.swap(order_);
  index_.clear();
  bytes_ = 0;
}

uint64_t MemoryCache::bytes() const {
  std::lock_guard lock(mutex_);
  return bytes_;
}

std::vector<std::string> MemoryCache::keys() const {
  std::lock_guard lock(mutex_);
  std::vector<std::string> out;
  for (const Entry& e : order_) out.push_back(e.key);
  return out;
}

}  // namespace snell::worker
