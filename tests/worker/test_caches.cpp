// The worker's caches over a Source of the test's own: meshes fetched once and
// hash-checked, scenes built once, photon maps in the same byte budget as
// scenes and meshes, and what cannot fit refused with the field that decides it.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "caches.h"
#include "memory.h"

namespace snell::worker {
namespace {

const std::string kObj = "v -0.5 0 -0.5\nv 0.5 0 -0.5\nv 0.5 0.6 -0.5\nv -0.5 0.6 -0.5\nf 1 2 3\nf 1 3 4\n";

std::string read_text(const std::string& path) {
  std::ifstream in(std::string(SNELL_SOURCE_DIR) + "/" + path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The Cornell box at 16x16 with an uploaded mesh beside its boxes.
v1::Scene scene_with_mesh(const std::string& sha) {
  v1::Scene scene = parse_scene_json(read_text("renderer/scenes/cornell.json"));
  scene.mutable_camera()->set_width(16);
  scene.mutable_camera()->set_height(16);
  auto* shape = scene.add_shapes();
  shape->mutable_mesh()->set_blob(sha);
  shape->mutable_mesh()->set_file("panel.obj");
  return scene;
}

class TestSource final : public Source {
 public:
  explicit TestSource(std::string mesh) : mesh(std::move(mesh)), sha(sha256_hex(this->mesh)) {}
  v1::GetSceneReply scene(const v1::TileTask&) override {
    ++scene_calls;
    v1::GetSceneReply reply;
    *reply.mutable_scene() = scene_with_mesh(sha);
    reply.add_blobs(sha);
    return reply;
  }
  std::string blob(const std::string& want, const v1::TileTask&, uint64_t max_bytes,
                   const std::atomic<bool>&) override {
    ++blob_calls;
    EXPECT_EQ(want, sha);
    if (mesh.size() > max_bytes) throw OverBudget("", "too large", mesh.size(), max_bytes);
    return corrupt ? mesh + " " : mesh;
  }
  std::string mesh, sha;
  bool corrupt = false;
  int scene_calls = 0, blob_calls = 0;
};

v1::TileTask task(const std::string& integrator, uint32_t pass = 0, const std::string& job = "job1") {
  v1::TileTask t;
  t.set_job_id(job);
  t.set_render_name(integrator);
  t.set_scene_id("scene-a");
  t.set_seed(5);
  t.set_pass(pass);
  t.set_first(pass);
  t.set_count(1);
  t.mutable_tile()->set_width(16);
  t.mutable_tile()->set_height(16);
  if (integrator == "pm") t.mutable_integrator()->mutable_pm()->set_photons_per_pass(20000);
  else t.mutable_integrator()->mutable_pt();
  return t;
}

// Render a task's tile: for pm, this builds the pass's photon map.
void render(Caches& caches, const v1::TileTask& t) {
  std::atomic<bool> cancel{false};
  auto prepared = caches.prepare(t, cancel);
  ASSERT_TRUE(prepared);
  TileBuffer tile(Rect{0, 0, 16, 16});
  v1::RenderStats stats;
  prepared->renderer->render({Rect{0, 0, 16, 16}, t.first(), t.count(), t.seed()}, tile, stats, 1, &cancel);
}

// What the scene and one pass's photon map take, measured with room to spare.
struct Sizes {
  uint64_t scene_and_blob = 0, map = 0;
};
Sizes measure() {
  TestSource source(kObj);
  Caches caches(source, uint64_t(1) << 30);
  std::atomic<bool> cancel{false};
  caches.prepare(task("pm"), cancel);
  Sizes s;
  s.scene_and_blob = caches.memory().bytes();
  render(caches, task("pm"));
  s.map = caches.memory().bytes() - s.scene_and_blob;
  return s;
}

TEST(Caches, FetchEachMeshOnceAndBuildEachSceneOnce) {
  TestSource source(kObj);
  Caches caches(source, uint64_t(1) << 30);
  std::atomic<bool> cancel{false};
  auto pt = caches.prepare(task("pt"), cancel);
  auto pm = caches.prepare(task("pm"), cancel);
  auto again = caches.prepare(task("pt"), cancel);
  ASSERT_TRUE(pt && pm && again);
  EXPECT_EQ(source.scene_calls, 1);
  EXPECT_EQ(source.blob_calls, 1);
  EXPECT_EQ(pt->scene, pm->scene);            // one built scene
  EXPECT_EQ(pt->renderer, again->renderer);   // one renderer per integrator configuration
  EXPECT_NE(pt->renderer, pm->renderer);
  EXPECT_EQ(caches.memory().keys(), (std::vector<std::string>{"scene/scene-a", "blob/" + source.sha}));
}

TEST(Caches, ACorruptedMeshIsRefusedAndNotKept) {
  TestSource source(kObj);
  source.corrupt = true;
  Caches caches(source, uint64_t(1) << 30);
  std::atomic<bool> cancel{false};
  try {
    caches.prepare(task("pt"), cancel);
    FAIL() << "expected the hash check to refuse the blob";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("arrived corrupted"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(caches.memory().keys().empty());
  source.corrupt = false;
  EXPECT_TRUE(caches.prepare(task("pt"), cancel));  // fetched again, intact this time
  EXPECT_EQ(source.blob_calls, 2);
}

TEST(Caches, AMeshOverTheBudgetNamesItsField) {
  TestSource source(kObj);
  Caches caches(source, kObj.size() - 1);
  std::atomic<bool> cancel{false};
  try {
    caches.prepare(task("pt"), cancel);
    FAIL() << "expected OverBudget";
  } catch (const OverBudget& e) {
    EXPECT_EQ(e.field(), "shapes[8].mesh.file");  // cornell.json has 8 shapes; ours is the ninth
    EXPECT_FALSE(e.ever_fits());
  }
}

TEST(Caches, ASceneOverTheBudgetStopsItsBuildAndIsNotKept) {
  TestSource source(kObj);
  Caches caches(source, 4096);  // the mesh fits, the built scene does not
  std::atomic<bool> cancel{false};
  try {
    caches.prepare(task("pt"), cancel);
    FAIL() << "expected BuildAborted";
  } catch (const BuildAborted& e) {
    EXPECT_EQ(e.reason(), BuildAborted::Reason::kOverMemory) << e.what();
    EXPECT_EQ(e.field(), "shapes");
  }
  EXPECT_LE(caches.memory().bytes(), 4096u);
  EXPECT_EQ(caches.memory().keys(), (std::vector<std::string>{"blob/" + source.sha}));
}

TEST(Caches, PhotonMapsShareTheBudgetAndAreReportedPerPass) {
  const Sizes size = measure();
  ASSERT_GT(size.map, 100000u);
  {
    TestSource source(kObj);
    Caches caches(source, uint64_t(1) << 30);
    for (uint32_t pass : {0, 1, 2}) render(caches, task("pm", pass));
    const auto held = caches.held_passes();
    ASSERT_EQ(held.size(), 3u);
    for (uint32_t pass : {0, 1, 2}) {
      EXPECT_EQ(held[pass].job_id, "job1");
      EXPECT_EQ(held[pass].render_name, "pm");
      EXPECT_EQ(held[pass].pass, pass);
    }
  }
  // Room for the scene and one and a half maps: each new pass's map evicts the last one.
  TestSource source(kObj);
  const uint64_t budget = size.scene_and_blob + size.map * 3 / 2;
  Caches caches(source, budget);
  for (uint32_t pass : {0, 1, 2}) {
    render(caches, task("pm", pass));
    EXPECT_LE(caches.memory().bytes(), budget);
    const auto held = caches.held_passes();
    ASSERT_EQ(held.size(), 1u) << "pass " << pass;
    EXPECT_EQ(held[0].pass, pass);
  }
  EXPECT_EQ(source.scene_calls, 1);  // the scene, in use each time, was never evicted
}

// What the photon map of a task's pass does when the budget is short: over
// the whole budget it can never fit (a permanent failure), beside maps in use
// it may fit later (transient).
void expect_over_budget(Caches& caches, const v1::TileTask& t, bool ever_fits) {
  std::atomic<bool> cancel{false};
  auto prepared = caches.prepare(t, cancel);
  ASSERT_TRUE(prepared);
  TileBuffer tile(Rect{0, 0, 16, 16});
  v1::RenderStats stats;
  try {
    prepared->renderer->render({Rect{0, 0, 16, 16}, t.first(), 1, t.seed()}, tile, stats, 1, &cancel);
    FAIL() << "expected OverBudget";
  } catch (const OverBudget& e) {
    EXPECT_EQ(e.field(), "params.photons_per_pass");
    EXPECT_EQ(e.ever_fits(), ever_fits) << e.what();
    EXPECT_NE(e.message().find("would take about"), std::string::npos) << e.what();
  }
  EXPECT_LE(caches.memory().bytes(), caches.memory().capacity());
}

TEST(Caches, AMapLargerThanTheBudgetCanNeverFit) {
  const Sizes size = measure();
  TestSource source(kObj);
  Caches caches(source, size.scene_and_blob + size.map / 2);
  expect_over_budget(caches, task("pm"), false);
}

TEST(Caches, AMapThatCannotFitBesideMapsInUseMayFitLater) {
  const Sizes size = measure();
  TestSource source(kObj);
  Caches caches(source, size.scene_and_blob + size.map * 3 / 2);
  render(caches, task("pm", 0));
  std::shared_ptr<const void> in_use;  // another task renders with pass 0's map
  for (const auto& key : caches.memory().keys())
    if (key.rfind("photon-map/", 0) == 0) in_use = caches.memory().find(key);
  ASSERT_TRUE(in_use);
  expect_over_budget(caches, task("pm", 1), true);
  in_use.reset();
  render(caches, task("pm", 1));  // now pass 0's map can go
  ASSERT_EQ(caches.held_passes().size(), 1u);
  EXPECT_EQ(caches.held_passes()[0].pass, 1u);
}

TEST(Caches, ASceneBuildStopsAtItsTimeBudget) {
  std::atomic<bool> cancel{false};
  TestSource source(kObj);
  Caches caches(source, uint64_t(1) << 30, 1e-9);  // no build is that quick
  try {
    caches.prepare(task("pt"), cancel);
    FAIL() << "expected BuildAborted";
  } catch (const BuildAborted& e) {
    EXPECT_EQ(e.reason(), BuildAborted::Reason::kOverTime);
  }
}

TEST(Caches, ACancelledTaskFetchesAndBuildsNothing) {
  TestSource source(kObj);
  Caches caches(source, uint64_t(1) << 30);
  std::atomic<bool> cancel{true};
  EXPECT_FALSE(caches.prepare(task("pt"), cancel));
  EXPECT_EQ(source.blob_calls, 0);
  EXPECT_TRUE(caches.memory().keys().empty());
}

}  // namespace
}  // namespace snell::worker
