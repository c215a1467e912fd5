// The stop logic: a request wakes waits, runs its callback once, and is timed
// from when it was made.
#include <gtest/gtest.h>

#include <thread>

#include "stop.h"

namespace snell::worker {
namespace {

using namespace std::chrono_literals;

TEST(Stop, StartsUnrequested) {
  Stop stop;
  EXPECT_FALSE(stop.requested());
  EXPECT_EQ(stop.seconds_since(), 0.0);
  EXPECT_FALSE(stop.wait_for(0ms));
}

TEST(Stop, ARequestWakesAWaitAndCallsBackOnce) {
  Stop stop;
  int calls = 0;
  stop.on_request([&] { ++calls; });
  std::thread requester([&] { stop.request(); });
  EXPECT_TRUE(stop.wait_for(1h));  // returns because of the request, not the hour
  requester.join();
  stop.request();  // a second signal changes nothing
  EXPECT_EQ(calls, 1);
  EXPECT_TRUE(stop.requested());
  EXPECT_TRUE(stop.wait_for(1h));
}

TEST(Stop, IsTimedFromTheRequest) {
  Stop stop;
  const auto before = Stop::Clock::now();
  stop.request();
  const auto after = Stop::Clock::now();
  EXPECT_GE(stop.when(), before);
  EXPECT_LE(stop.when(), after);
  EXPECT_GE(stop.seconds_since(), 0.0);
}

}  // namespace
}  // namespace snell::worker
