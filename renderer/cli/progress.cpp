#include "progress.h"

#include <cstdio>
#include <string>

namespace snell::cli {

Progress::Progress(uint64_t pixel_samples_total, bool terminal) : total_(pixel_samples_total), terminal_(terminal) {}

void Progress::update(const ImageProgress& p) {
  // A terminal redraws at most ten times a second; a log gets a line every five seconds.
  const double interval = terminal_ ? 0.1 : 5.0;
  if (p.tiles_done != p.tiles_total && p.seconds - last_print_ < interval) return;
  last_print_ = p.seconds;
  const double fraction = p.tiles_total ? double(p.tiles_done) / p.tiles_total : 1.0;
  const double rate = p.seconds > 0 ? fraction * double(total_) / p.seconds : 0;
  const double eta = fraction > 0 ? p.seconds * (1 - fraction) / fraction : 0;
  if (terminal_) {
    const int width = 30, filled = int(fraction * width);
    std::fprintf(stderr, "\r[%s%s] %3d%%  %d/%d tiles  %.2f Msamples/s  ETA %.0fs ", std::string(filled, '#').c_str(),
                 std::string(width - filled, ' ').c_str(), int(fraction * 100), p.tiles_done, p.tiles_total,
                 rate * 1e-6, eta);
  } else {
    std::fprintf(stderr, "progress: %d/%d tiles (%.0f%%), %.2f Msamples/s, ETA %.0fs\n", p.tiles_done, p.tiles_total,
                 fraction * 100, rate * 1e-6, eta);
  }
  std::fflush(stderr);
}

void Progress::finish(double seconds) {
  if (terminal_) std::fprintf(stderr, "\n");
}

}  // namespace snell::cli
