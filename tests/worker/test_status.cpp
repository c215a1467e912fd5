// What the worker does with each gRPC status, as the queue protocol says
// (proto/queue.proto, "status codes").
#include <gtest/gtest.h>

#include "client.h"

namespace snell::worker {
namespace {

using grpc::StatusCode;

TEST(Status, ReactionsFollowTheQueueProtocol) {
  EXPECT_EQ(reaction_to(StatusCode::OK), Reaction::Done);
  EXPECT_EQ(reaction_to(StatusCode::UNAVAILABLE), Reaction::FailOver);  // Redis down, coordinator restarting
  EXPECT_EQ(reaction_to(StatusCode::DEADLINE_EXCEEDED), Reaction::FailOver);
  EXPECT_EQ(reaction_to(StatusCode::CANCELLED), Reaction::Retry);
  EXPECT_EQ(reaction_to(StatusCode::UNAUTHENTICATED), Reaction::Reauthenticate);  // log and back off, never crash
  EXPECT_EQ(reaction_to(StatusCode::PERMISSION_DENIED), Reaction::DropTask);
  EXPECT_EQ(reaction_to(StatusCode::NOT_FOUND), Reaction::DropTask);
  EXPECT_EQ(reaction_to(StatusCode::INVALID_ARGUMENT), Reaction::Refused);  // not retried
  EXPECT_EQ(reaction_to(StatusCode::RESOURCE_EXHAUSTED), Reaction::Refused);
  EXPECT_EQ(reaction_to(StatusCode::UNIMPLEMENTED), Reaction::Refused);
  EXPECT_EQ(reaction_to(StatusCode::UNKNOWN), Reaction::RetryAWhile);
}

TEST(Status, OnlyDeniedAndGoneDropATask) {
  for (auto code : {StatusCode::PERMISSION_DENIED, StatusCode::NOT_FOUND})
    EXPECT_TRUE(CallFailed("GetScene", grpc::Status(code, "x")).drops_task());
  for (auto code : {StatusCode::UNAVAILABLE, StatusCode::INVALID_ARGUMENT, StatusCode::UNAUTHENTICATED})
    EXPECT_FALSE(CallFailed("GetScene", grpc::Status(code, "x")).drops_task());
}

TEST(Status, AddressesFromCommasAndRepeats) {
  EXPECT_EQ(split_addresses({"a:1,b:2", "c:3", ",d:4,"}), (std::vector<std::string>{"a:1", "b:2", "c:3", "d:4"}));
}

}  // namespace
}  // namespace snell::worker
