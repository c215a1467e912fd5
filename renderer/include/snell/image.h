// Image files. Kept apart from the rest of the library: OpenImageIO's headers
// break protobuf's when they share a translation unit.
#pragma once

#include <string>
#include <vector>

#include "snell/tile_buffer.h"

namespace snell {

// Write a full-image buffer: R, G, B (the mean), variance.R/G/B (variance of
// the mean) and samples, as 32-bit float EXR. A .png path writes an sRGB
// preview of the mean instead. Throws InputError("output") on failure.
void write_image(const std::string& path, const TileBuffer& image);

// Throw InputError("output") now, before a render, if write_image could not
// write this path (unknown type, missing directory).
void check_output_path(const std::string& path);

// Mean and variance of the mean per pixel, as floats, the way the EXR holds them.
struct ImageStats {
  int width = 0, height = 0;
  std::vector<float> rgb;       // 3 per pixel
  std::vector<float> variance;  // 3 per pixel
  std::vector<float> samples;   // 1 per pixel
};
ImageStats image_stats(const TileBuffer& image);
// Read an EXR written by write_image (used by tests and tools).
ImageStats read_exr(const std::string& path);

}  // namespace snell
