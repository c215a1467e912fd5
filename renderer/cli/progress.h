// Render progress on stderr: a bar with tiles, samples per second and an ETA on
// a terminal, and a plain line now and then otherwise.
#pragma once

#include <cstdint>

#include "snell/render.h"

namespace snell::cli {

class Progress {
 public:
  Progress(uint64_t pixel_samples_total, bool terminal);
  void update(const ImageProgress& p);
  void finish(double seconds);

 private:
  uint64_t total_;
  bool terminal_;
  double last_print_ = -1;
};

}  // namespace snell::cli
