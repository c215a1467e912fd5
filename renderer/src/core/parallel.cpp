#include "core/parallel.h"

#include <time.h>
#include <xmmintrin.h>

#include <tbb/task_arena.h>

namespace snell {

ScopedFlushDenormals::ScopedFlushDenormals() : saved_(_mm_getcsr()) {
  _mm_setcsr(saved_ | 0x8040u);  // FTZ and DAZ
}
ScopedFlushDenormals::~ScopedFlushDenormals() { _mm_setcsr(saved_); }

double thread_cpu_seconds() {
  timespec t;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}

void run_in_arena(int threads, const std::function<void()>& f) {
  // Even one thread gets an arena of its own: parallel work inside f (a tile
  // loop, a photon-map build) must not spill onto every core of the machine.
  if (threads <= 0) {
    f();
    return;
  }
  tbb::task_arena arena(threads);
  arena.execute(f);
}

}  // namespace snell
