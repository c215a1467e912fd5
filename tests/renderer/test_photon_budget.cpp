// Photon maps under a host's memory budget: a build stops on the cancel flag
// and before it outgrows its budget, maps live in the host's store (so a host
// bounds them with everything else it keeps), and a renderer reports which
// passes' maps it holds.
#include <gtest/gtest.h>

#include <map>
#include <mutex>

#include <tbb/task_arena.h>

#include "integrators/photon.h"
#include "support.h"

namespace snell::test {
namespace {

// A store that keeps everything and counts, with a fixed room and capacity.
class CountingStore final : public SharedStore {
 public:
  explicit CountingStore(uint64_t capacity) : capacity_(capacity) {}
  std::shared_ptr<const void> find(const std::string& key) override {
    std::lock_guard lock(mutex_);
    auto it = entries.find(key);
    return it == entries.end() ? nullptr : it->second.first;
  }
  void put(const std::string& key, std::shared_ptr<const void> value, uint64_t bytes) override {
    std::lock_guard lock(mutex_);
    entries[key] = {std::move(value), bytes};
  }
  void erase(const std::string& key) override {
    std::lock_guard lock(mutex_);
    entries.erase(key);
  }
  uint64_t room() const override { return capacity_; }
  uint64_t capacity() const override { return capacity_; }
  std::map<std::string, std::pair<std::shared_ptr<const void>, uint64_t>> entries;

 private:
  std::mutex mutex_;
  uint64_t capacity_;
};

PhotonTraceOptions options(uint32_t photons) {
  PhotonTraceOptions o;
  o.seed = 3;
  o.pass = 1;
  o.photons = photons;
  return o;
}

TEST(PhotonBudget, BytesPerPhotonBoundHoldsForRealMaps) {
  for (const char* name : {"cornell", "glass"}) {
    auto scene = build(example_scene(name, 16, 16));
    const auto map = PhotonMap::build(*scene, options(50000));
    ASSERT_GT(map->photons().size(), 1000u);
    std::printf("%s: %zu photons, %zu bytes, %.1f bytes per photon (bound %llu bytes)\n", name,
                map->photons().size(), map->bytes(), double(map->bytes()) / double(map->photons().size()),
                (unsigned long long)PhotonMap::max_bytes(map->photons().size()));
    EXPECT_LE(map->bytes(), PhotonMap::max_bytes(map->photons().size())) << name;
  }
  for (size_t n : {0, 1, 20, 300}) {  // tiny maps: the index's fixed cost
    std::vector<Photon> photons(n, Photon{Vec3(), Vec3(0, 1, 0), Vec3(0, 1, 0), Rgb(1)});
    for (size_t i = 0; i < n; ++i) photons[i].p = Vec3(float(i % 7), float(i % 5), float(i));
    EXPECT_LE(PhotonMap::from_photons(photons, 100)->bytes(), PhotonMap::max_bytes(n)) << n;
  }
}

TEST(PhotonBudget, BuildStopsBeforeOutgrowingItsBudget) {
  auto scene = build(example_scene("cornell", 16, 16));
  const auto full = PhotonMap::build(*scene, options(100000));
  const uint64_t budget = full->bytes() / 4;
  PhotonBuild within;
  tbb::task_arena(1).execute([&] { within = PhotonMap::build(*scene, options(100000), {nullptr, budget}); });
  EXPECT_EQ(within.status, PhotonBuild::Status::OverBudget);
  EXPECT_EQ(within.map, nullptr);
  // It stopped early, and says what the whole map would take, extrapolated from
  // the ~25,000 photons traced: within 5%, where photons storing independently
  // (about one each here) give a relative standard error near 1%.
  EXPECT_GT(within.bytes, budget);
  EXPECT_NEAR(double(within.bytes), double(PhotonMap::max_bytes(full->photons().size())),
              0.05 * double(within.bytes));
  const PhotonBuild roomy = PhotonMap::build(*scene, options(100000), {nullptr, full->bytes() * 2});
  ASSERT_EQ(roomy.status, PhotonBuild::Status::Built);
  EXPECT_EQ(roomy.map->photons().size(), full->photons().size());
}

TEST(PhotonBudget, BuildStopsOnCancel) {
  auto scene = build(example_scene("cornell", 16, 16));
  std::atomic<bool> cancel{true};
  const PhotonBuild b = PhotonMap::build(*scene, options(100000), {&cancel});
  EXPECT_EQ(b.status, PhotonBuild::Status::Cancelled);
  EXPECT_EQ(b.map, nullptr);
}

TEST(PhotonBudget, MapsLiveInTheHostsStoreAndLeaveWithTheRenderer) {
  auto scene = build(example_scene("cornell", 16, 16));
  auto store = std::make_shared<CountingStore>(uint64_t(1) << 30);
  auto renderer = Renderer::create(scene, integrator_from_params("pm", {{"photons_per_pass", "5000"}}), {store});
  v1::RenderStats stats;
  renderer->prepare(7, 2, 2, stats);  // passes 2 and 3
  renderer->prepare(7, 2, 1, stats);  // found, not rebuilt
  EXPECT_EQ(stats.photon_maps_built(), 2u);
  ASSERT_EQ(store->entries.size(), 2u);
  for (const auto& [key, entry] : store->entries) {
    const auto& map = *std::static_pointer_cast<const PhotonMap>(entry.first);
    EXPECT_EQ(entry.second, map.bytes()) << key;  // charged what it takes
  }
  EXPECT_EQ(renderer->held_passes(7), (std::vector<uint32_t>{2, 3}));
  EXPECT_TRUE(renderer->held_passes(8).empty());
  store->erase(store->entries.begin()->first);  // the host evicts pass 2
  EXPECT_EQ(renderer->held_passes(7), (std::vector<uint32_t>{3}));
  renderer.reset();
  EXPECT_TRUE(store->entries.empty());
}

TEST(PhotonBudget, RendererNamesTheParameterWhenAMapCannotFit) {
  auto scene = build(example_scene("cornell", 16, 16));
  auto store = std::make_shared<CountingStore>(100000);  // 100 kB: about 2000 photons
  auto renderer = Renderer::create(scene, integrator_from_params("pm", {{"photons_per_pass", "200000"}}), {store});
  v1::RenderStats stats;
  try {
    renderer->prepare(1, 0, 1, stats);
    FAIL() << "expected OverBudget";
  } catch (const OverBudget& e) {
    EXPECT_EQ(e.field(), "params.photons_per_pass");
    EXPECT_FALSE(e.ever_fits());
    EXPECT_NE(e.message().find("photon map of pass 0"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(store->entries.empty());
  EXPECT_TRUE(renderer->held_passes(1).empty());
}

TEST(PhotonBudget, CancelledBuildIsNotKeptAndRebuildsLater) {
  auto scene = build(example_scene("cornell", 16, 16));
  auto renderer = Renderer::create(scene, integrator_from_params("pm", {{"photons_per_pass", "5000"}}));
  auto& pm = dynamic_cast<PhotonMapper&>(*renderer);
  v1::RenderStats stats;
  std::atomic<bool> cancel{true};
  EXPECT_EQ(pm.photon_map(1, 0, stats, &cancel), nullptr);
  TileBuffer tile(Rect{0, 0, 4, 4});
  renderer->render({Rect{0, 0, 4, 4}, 0, 1, 1}, tile, stats, 1, &cancel);
  EXPECT_EQ(tile.samples()[0], 0u);  // nothing rendered without a map
  EXPECT_NE(pm.photon_map(1, 0, stats), nullptr);
  EXPECT_EQ(stats.photon_maps_built(), 1u);
}

}  // namespace
}  // namespace snell::test
