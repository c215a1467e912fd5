// The heartbeat loop's timing and decisions, driven through tick() with a
// clock and a HeartbeatCall of the test's own: no coordinator, no sleeping.
#include <gtest/gtest.h>

#include "heartbeat.h"

namespace snell::worker {
namespace {

using namespace std::chrono_literals;
using Clock = Heartbeat::Clock;

v1::TileTask task(const std::string& lease, uint32_t heartbeat_ms = 300) {
  v1::TileTask t;
  t.set_lease_id(lease);
  t.set_attempt(1);
  t.set_heartbeat_ms(heartbeat_ms);
  return t;
}

// Records every beat; answers with `verdicts` (by lease id; keep going when absent) or not at all.
struct FakeCall {
  std::vector<std::vector<std::string>> beats;
  std::map<std::string, LeaseVerdict> verdicts;
  bool reachable = true;
  HeartbeatCall call() {
    return [this](const std::vector<v1::TileTask>& tasks) -> std::optional<std::vector<LeaseVerdict>> {
      std::vector<std::string> ids;
      std::vector<LeaseVerdict> out;
      for (const auto& t : tasks) {
        ids.push_back(t.lease_id());
        out.push_back(verdicts.count(t.lease_id()) ? verdicts[t.lease_id()] : LeaseVerdict{});
      }
      beats.push_back(ids);
      if (!reachable) return std::nullopt;
      return out;
    };
  }
};

TEST(Heartbeat, OneBeatForEveryHeldLeaseEachInterval) {
  Stop stop;
  FakeCall fake;
  Heartbeat hb(fake.call(), stop, 2.0);
  const auto t0 = Clock::now();
  EXPECT_EQ(hb.tick(t0), t0 + Heartbeat::kMinInterval);  // nothing held: nothing due
  auto a = std::make_shared<Held>(task("a"));
  auto b = std::make_shared<Held>(task("b"));
  hb.hold(a);
  hb.hold(b);
  EXPECT_EQ(hb.tick(t0), t0 + 300ms);  // the first beat an interval after the leases arrive
  EXPECT_EQ(hb.tick(t0 + 299ms), t0 + 300ms);
  EXPECT_TRUE(fake.beats.empty());
  EXPECT_EQ(hb.tick(t0 + 300ms), t0 + 600ms);
  ASSERT_EQ(fake.beats.size(), 1u);
  EXPECT_EQ(fake.beats[0], (std::vector<std::string>{"a", "b"}));  // one call for both
  hb.tick(t0 + 450ms);
  EXPECT_EQ(fake.beats.size(), 1u);
  hb.drop(*a);  // delivered: no more beats for it
  hb.tick(t0 + 600ms);
  ASSERT_EQ(fake.beats.size(), 2u);
  EXPECT_EQ(fake.beats[1], (std::vector<std::string>{"b"}));
  EXPECT_EQ(a->ending(), Ending::None);
  EXPECT_FALSE(b->cancel());
}

TEST(Heartbeat, TheShortestIntervalAskedForWins) {
  Stop stop;
  FakeCall fake;
  Heartbeat hb(fake.call(), stop, 2.0);
  hb.hold(std::make_shared<Held>(task("slow", 1000)));
  hb.hold(std::make_shared<Held>(task("fast", 200)));
  const auto t0 = Clock::now();
  EXPECT_EQ(hb.tick(t0), t0 + 200ms);
  hb.hold(std::make_shared<Held>(task("silly", 1)));  // never faster than kMinInterval
  hb.tick(t0 + 200ms);
  EXPECT_EQ(hb.tick(t0 + 200ms), t0 + 200ms + Heartbeat::kMinInterval);
}

TEST(Heartbeat, AStallSkipsMissedBeatsRatherThanBurstingThem) {
  Stop stop;
  FakeCall fake;
  Heartbeat hb(fake.call(), stop, 2.0);
  hb.hold(std::make_shared<Held>(task("a")));
  const auto t0 = Clock::now();
  hb.tick(t0);
  EXPECT_EQ(hb.tick(t0 + 2000ms), t0 + 2300ms);  // five beats late: one now, the next an interval on
  EXPECT_EQ(fake.beats.size(), 1u);
}

TEST(Heartbeat, EndsExactlyTheLeasesTheCoordinatorStops) {
  Stop stop;
  FakeCall fake;
  Heartbeat hb(fake.call(), stop, 2.0);
  auto a = std::make_shared<Held>(task("a"));
  auto b = std::make_shared<Held>(task("b"));
  hb.hold(a);
  hb.hold(b);
  const auto t0 = Clock::now();
  hb.tick(t0);
  hb.tick(t0 + 300ms);
  EXPECT_EQ(a->ending(), Ending::None);
  fake.verdicts["a"] = {false, "cancelled: job cancelled"};
  hb.tick(t0 + 600ms);  // the first beat after the cancel ends it
  EXPECT_EQ(a->ending(), Ending::Stopped);
  EXPECT_TRUE(a->cancel());
  EXPECT_EQ(a->detail(), "cancelled: job cancelled");
  EXPECT_EQ(b->ending(), Ending::None);
  EXPECT_FALSE(b->cancel());
  EXPECT_EQ(hb.held(), 1u);
  hb.tick(t0 + 900ms);
  EXPECT_EQ(fake.beats.back(), (std::vector<std::string>{"b"}));  // no beats for an ended lease
}

TEST(Heartbeat, AnUnansweredBeatEndsNothing) {
  Stop stop;
  FakeCall fake;
  fake.reachable = false;
  Heartbeat hb(fake.call(), stop, 2.0);
  auto a = std::make_shared<Held>(task("a"));
  hb.hold(a);
  const auto t0 = Clock::now();
  hb.tick(t0);
  for (int i = 1; i <= 10; ++i) hb.tick(t0 + i * 300ms);
  EXPECT_EQ(fake.beats.size(), 10u);  // it keeps trying, every interval
  EXPECT_EQ(a->ending(), Ending::None);
  EXPECT_EQ(hb.held(), 1u);
}

TEST(Heartbeat, ShutdownEndsEveryLeaseOnceTheGracePeriodIsOver) {
  Stop stop;
  FakeCall fake;
  Heartbeat hb(fake.call(), stop, 2.0);
  auto a = std::make_shared<Held>(task("a"));
  hb.hold(a);
  stop.request();
  const auto t = stop.when();
  hb.tick(t + 1999ms);  // within the grace: the tile may still finish
  EXPECT_EQ(a->ending(), Ending::None);
  hb.tick(t + 2000ms);
  EXPECT_EQ(a->ending(), Ending::ShuttingDown);
  EXPECT_TRUE(a->cancel());
  EXPECT_EQ(hb.held(), 0u);
}

TEST(Held, TheFirstEndingWins) {
  Held held(task("a"));
  held.end(Ending::Stopped, "lease lost: attempt 2 is current");
  held.end(Ending::ShuttingDown, "shutdown grace period over");
  EXPECT_EQ(held.ending(), Ending::Stopped);
  EXPECT_EQ(held.detail(), "lease lost: attempt 2 is current");
}

TEST(Heartbeat, ItsThreadBeatsUntilDestroyed) {
  Stop stop;
  std::mutex mutex;
  std::condition_variable beaten;
  int beats = 0;
  {
    Heartbeat hb(
        [&](const std::vector<v1::TileTask>& tasks) -> std::optional<std::vector<LeaseVerdict>> {
          std::lock_guard lock(mutex);
          ++beats;
          beaten.notify_all();
          return std::vector<LeaseVerdict>(tasks.size());
        },
        stop, 2.0);
    hb.hold(std::make_shared<Held>(task("a", 50)));
    hb.start();
    std::unique_lock lock(mutex);
    beaten.wait(lock, [&] { return beats >= 2; });
  }  // joins
  EXPECT_GE(beats, 2);
}

}  // namespace
}  // namespace snell::worker
