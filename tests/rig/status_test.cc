// Status and Result<T>: codes, messages, context prefixes and RIGSOLVE_RETURN_IF_ERROR.
#include "rigsolve/rig/status.h"

#include <gtest/gtest.h>

#include <memory>
#include <set>
#include <string>
#include <vector>

namespace rigsolve {
namespace {

// Every code, so that tests can walk them all.
const std::vector<StatusCode> kAllCodes = {
    StatusCode::kOk,           StatusCode::kInvalidArgument, StatusCode::kNotFound,
    StatusCode::kDataLoss,     StatusCode::kOutOfRange,      StatusCode::kFailedPrecondition,
    StatusCode::kUnimplemented, StatusCode::kIoError,        StatusCode::kInternal};

// Small functions that use RIGSOLVE_RETURN_IF_ERROR the way loaders do: each records how far it got.
Status FailIfNegative(int x) {
  return x < 0 ? InvalidArgument("x is " + std::to_string(x)) : Status::Ok();
}

Status CheckThenMark(int x, bool* reached_end) {
  RIGSOLVE_RETURN_IF_ERROR(FailIfNegative(x));
  *reached_end = true;
  return Status::Ok();
}

Result<int> DoubleIfValid(int x, bool* reached_end) {
  RIGSOLVE_RETURN_IF_ERROR(FailIfNegative(x));
  *reached_end = true;
  return 2 * x;
}

// Counts how often the macro evaluates its argument (it must be exactly once).
Status CountedCall(int* calls, Status result) {
  ++*calls;
  return result;
}

Status CallCountedOnce(int* calls, Status result) {
  RIGSOLVE_RETURN_IF_ERROR(CountedCall(calls, result));
  return Status::Ok();
}

TEST(StatusResult, DefaultIsOk) {
  const Status s;
  EXPECT_TRUE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kOk);
  EXPECT_TRUE(s.message().empty());
  EXPECT_EQ(s.ToString(), "ok");
  EXPECT_TRUE(Status::Ok().ok());
}

TEST(StatusResult, FactoriesSetCodeAndMessage) {
  struct Case {
    Status status;
    StatusCode code;
    const char* name;
  };
  const std::vector<Case> cases = {
      {InvalidArgument("m"), StatusCode::kInvalidArgument, "invalid_argument"},
      {NotFound("m"), StatusCode::kNotFound, "not_found"},
      {DataLoss("m"), StatusCode::kDataLoss, "data_loss"},
      {OutOfRange("m"), StatusCode::kOutOfRange, "out_of_range"},
      {Unimplemented("m"), StatusCode::kUnimplemented, "unimplemented"},
      {IoError("m"), StatusCode::kIoError, "io_error"},
      {Status(StatusCode::kFailedPrecondition, "m"), StatusCode::kFailedPrecondition, "failed_precondition"},
      {Status(StatusCode::kInternal, "m"), StatusCode::kInternal, "internal"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    EXPECT_FALSE(c.status.ok());
    EXPECT_EQ(c.status.code(), c.code);
    EXPECT_EQ(c.status.message(), "m");
    EXPECT_EQ(c.status.ToString(), std::string(c.name) + ": m");
  }
}

TEST(StatusResult, CodeNamesAreDistinctLowerCase) {
  std::set<std::string> names;
  for (StatusCode code : kAllCodes) {
    const std::string name = StatusCodeName(code);
    EXPECT_FALSE(name.empty());
    for (char ch : name) EXPECT_TRUE((ch >= 'a' && ch <= 'z') || ch == '_') << name;
    names.insert(name);
  }
  EXPECT_EQ(names.size(), kAllCodes.size());
  EXPECT_STREQ(StatusCodeName(StatusCode::kOk), "ok");
  // A value outside the enumeration (e.g. read from a newer file format) still has a printable name.
  EXPECT_STREQ(StatusCodeName(static_cast<StatusCode>(999)), "unknown");
}

TEST(StatusResult, WithContextPrefixesAndKeepsCode) {
  const Status base = NotFound("joint 'hand_l' is missing");
  const Status s = base.WithContext("RiggedFigure.glb");
  EXPECT_EQ(s.code(), StatusCode::kNotFound);
  EXPECT_EQ(s.message(), "RiggedFigure.glb: joint 'hand_l' is missing");
  EXPECT_EQ(s.ToString(), "not_found: RiggedFigure.glb: joint 'hand_l' is missing");
  // The original is left untouched, and contexts nest outermost first.
  EXPECT_EQ(base.message(), "joint 'hand_l' is missing");
  EXPECT_EQ(base.WithContext("skin 0").WithContext("a.glb").message(), "a.glb: skin 0: joint 'hand_l' is missing");
}

TEST(StatusResult, WithContextOnOkStaysOk) {
  const Status s = Status::Ok().WithContext("a.glb");
  EXPECT_TRUE(s.ok());
  EXPECT_TRUE(s.message().empty());
  EXPECT_EQ(s.ToString(), "ok");
}

TEST(ResultResult, HoldsValue) {
  Result<std::string> r(std::string("abc"));
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r.status().ok());
  EXPECT_EQ(r.value(), "abc");
  EXPECT_EQ(*r, "abc");
  EXPECT_EQ(r->size(), 3u);
  r.value() += "d";  // the value is mutable in place
  EXPECT_EQ(*r, "abcd");
}

TEST(ResultResult, HoldsError) {
  const Result<int> r(DataLoss("truncated buffer"));
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_EQ(r.status().message(), "truncated buffer");
}

TEST(ResultResult, MovesOutMoveOnlyValue) {
  Result<std::unique_ptr<int>> r(std::make_unique<int>(7));
  ASSERT_TRUE(r.ok());
  std::unique_ptr<int> p = std::move(r).value();
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(*p, 7);
}

TEST(ResultResult, FromOkStatusIsAnError) {
  // Building a Result from an ok Status is a programmer error: a debug assertion, and in release builds
  // an internal error rather than a Result that claims a value it does not have.
#ifdef NDEBUG
  const Result<int> r{Status::Ok()};
  EXPECT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInternal);
#else
  EXPECT_DEATH({ Result<int> r{Status::Ok()}; (void)r; }, "must carry an error");
#endif
}

TEST(StatusResult, ReturnIfErrorPropagatesAndStops) {
  bool reached = false;
  const Status failed = CheckThenMark(-3, &reached);
  EXPECT_EQ(failed.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(failed.message(), "x is -3");
  EXPECT_FALSE(reached);

  reached = false;
  EXPECT_TRUE(CheckThenMark(3, &reached).ok());
  EXPECT_TRUE(reached);
}

TEST(StatusResult, ReturnIfErrorWorksInResultFunctions) {
  bool reached = false;
  const Result<int> failed = DoubleIfValid(-1, &reached);
  EXPECT_FALSE(failed.ok());
  EXPECT_EQ(failed.status().message(), "x is -1");
  EXPECT_FALSE(reached);

  const Result<int> fine = DoubleIfValid(4, &reached);
  ASSERT_TRUE(fine.ok());
  EXPECT_EQ(*fine, 8);
  EXPECT_TRUE(reached);
}

TEST(StatusResult, ReturnIfErrorEvaluatesOnce) {
  int calls = 0;
  EXPECT_TRUE(CallCountedOnce(&calls, Status::Ok()).ok());
  EXPECT_EQ(calls, 1);
  calls = 0;
  EXPECT_EQ(CallCountedOnce(&calls, IoError("disk")).code(), StatusCode::kIoError);
  EXPECT_EQ(calls, 1);
}

}  // namespace
}  // namespace rigsolve
