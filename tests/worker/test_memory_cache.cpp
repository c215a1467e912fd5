// The worker's one cache: bounded by bytes, least recently used out first,
// never evicting what is in use, and refusing what cannot fit.
#include <gtest/gtest.h>

#include "memory_cache.h"
#include "memory.h"

namespace snell::worker {
namespace {

std::shared_ptr<const void> value(int v) { return std::make_shared<const int>(v); }

TEST(MemoryCache, HoldsNoMoreBytesThanItsCapacity) {
  MemoryCache cache(100);
  cache.put("a", value(1), 40);
  cache.put("b", value(2), 40);
  EXPECT_EQ(cache.bytes(), 80u);
  cache.put("c", value(3), 40);  // a, the oldest, goes
  EXPECT_EQ(cache.bytes(), 80u);
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"c", "b"}));
  EXPECT_EQ(cache.find("a"), nullptr);
  cache.put("d", value(4), 100);  // everything else goes
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"d"}));
  EXPECT_EQ(cache.bytes(), 100u);
}

TEST(MemoryCache, AFindIsAUse) {
  MemoryCache cache(100);
  cache.put("a", value(1), 40);
  cache.put("b", value(2), 40);
  ASSERT_NE(cache.find("a"), nullptr);  // now b is the least recently used
  cache.put("c", value(3), 40);
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"c", "a"}));
  EXPECT_EQ(*cache.get<const int>("a"), 1);
}

TEST(MemoryCache, ReplacingAKeyRecountsItsBytes) {
  MemoryCache cache(100);
  cache.put("a", value(1), 40);
  cache.put("a", value(2), 70);
  EXPECT_EQ(cache.bytes(), 70u);
  EXPECT_EQ(*cache.get<const int>("a"), 2);
  cache.erase("a");
  EXPECT_EQ(cache.bytes(), 0u);
  EXPECT_TRUE(cache.keys().empty());
}

TEST(MemoryCache, WhatIsInUseStaysAndCountsAgainstTheBudget) {
  MemoryCache cache(100);
  cache.put("a", value(1), 40);
  const auto held = cache.find("a");  // the task at hand renders with it
  cache.put("b", value(2), 40);
  EXPECT_EQ(cache.room(), 60u);
  cache.put("c", value(3), 40);  // b goes, though a is older
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"c", "a"}));
  try {
    cache.put("d", value(4), 70);  // fits the budget, but not beside a
    FAIL() << "expected OverBudget";
  } catch (const OverBudget& e) {
    EXPECT_TRUE(e.ever_fits());
    EXPECT_EQ(e.needed(), 70u);
    EXPECT_NE(e.message().find("room for"), std::string::npos) << e.what();
  }
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"c", "a"}));  // a refusal evicts nothing
  EXPECT_LE(cache.bytes(), cache.capacity());
}

TEST(MemoryCache, RefusesWhatCanNeverFit) {
  MemoryCache cache(100);
  cache.put("a", value(1), 10);
  EXPECT_THROW(cache.put("big", value(2), 101), OverBudget);
  try {
    cache.put("big", value(2), 101);
  } catch (const OverBudget& e) {
    EXPECT_FALSE(e.ever_fits());
    EXPECT_EQ(e.capacity(), 100u);
  }
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"a"}));
}

// Evicting a scene destroys its renderers, which take their photon maps out of
// the same cache: values are released outside the cache's lock.
struct CallsBack {
  CallsBack(MemoryCache* c, std::string k) : cache(c), key(std::move(k)) {}
  ~CallsBack() { cache->erase(key); }
  MemoryCache* cache;
  std::string key;
};

TEST(MemoryCache, AnEvictedValueMayCallBackIntoTheCache) {
  MemoryCache cache(100);
  cache.put("map", value(1), 10);
  cache.put("scene", std::make_shared<const CallsBack>(&cache, "map"), 50);
  cache.find("map");
  cache.put("other", value(2), 50);  // evicts the scene, whose destructor erases the map
  EXPECT_EQ(cache.keys(), (std::vector<std::string>{"other"}));
  EXPECT_EQ(cache.bytes(), 50u);
  cache.put("scene", std::make_shared<const CallsBack>(&cache, "other"), 50);
  cache.clear();
  EXPECT_EQ(cache.bytes(), 0u);
}

TEST(MemoryBudget, ByteCountsWithUnits) {
  EXPECT_EQ(parse_bytes("1048576"), 1048576u);
  EXPECT_EQ(parse_bytes("512M"), 512u << 20);
  EXPECT_EQ(parse_bytes("4G"), 4ull << 30);
  EXPECT_EQ(parse_bytes("1.5GiB"), 3ull << 29);
  EXPECT_EQ(parse_bytes("64kb"), 64u << 10);
  for (const char* bad : {"", "x", "-5", "0", "3Q", "1e30", "nan"}) EXPECT_THROW(parse_bytes(bad), std::invalid_argument) << bad;
}

TEST(MemoryBudget, DefaultIsAShareOfWhatIsAvailable) {
  const uint64_t available = available_memory_bytes();
  EXPECT_GT(available, 64u << 20);
  EXPECT_EQ(default_memory_budget(), uint64_t(double(available) * kDefaultBudgetShare));
  const uint64_t rss = resident_bytes();
  EXPECT_GT(rss, 1u << 20);  // this test process, at least a megabyte
  EXPECT_LT(rss, available);
}

}  // namespace
}  // namespace snell::worker
