// Counts heap allocations made by this thread, for tests that assert a call allocates nothing.
// alloc_counter.cc replaces the global operator new (every form) for the whole ik_test executable, so
// only one file in the executable may do so, and, outside sanitizer builds on glibc, also interposes
// malloc / calloc / realloc / aligned allocation, which is what Eigen allocates with.
//
//   const int64_t news = ThreadNewCalls(), mallocs = ThreadMallocCalls();
//   solver.Solve(targets, &pose, &report);
//   EXPECT_EQ(ThreadNewCalls() - news, 0);
//   if (MallocCounted()) EXPECT_EQ(ThreadMallocCalls() - mallocs, 0);
#pragma once

#include <cstdint>

namespace rigsolve::testing {

int64_t ThreadNewCalls();
int64_t ThreadMallocCalls();  // includes the mallocs behind operator new
bool MallocCounted();         // whether ThreadMallocCalls counts anything in this build

}  // namespace rigsolve::testing
