// Threads: task arenas sized by the caller, and the floating-point mode every
// render thread runs in.
#pragma once

#include <functional>

namespace snell {

// Run f on at most `threads` threads, in an arena of its own (0: in the
// caller's arena, by default every core).
void run_in_arena(int threads, const std::function<void()>& f);

// CPU time of the calling thread, in seconds (time it ran, not time it waited).
double thread_cpu_seconds();

// Flush denormals to zero on this thread for its lifetime (Embree's advice).
class ScopedFlushDenormals {
 public:
  ScopedFlushDenormals();
  ~ScopedFlushDenormals();

 private:
  unsigned saved_;
};

}  // namespace snell
