// Image files. Kept apart from the rest of the library: OpenImageIO's headers
// break protobuf's when they share a translation unit.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "snell/tile_buffer.h"

namespace snell {

// Attributes an EXR carries besides its channels (the error estimate).
struct ImageMetadata {
  std::vector<std::pair<std::string, double>> numbers;
  std::vector<std::pair<std::string, std::string>> text;
};

// Write a full-image buffer: R, G, B (the mean), variance.R/G/B (variance of
// the mean), samples and error (the pixel's estimated standard error, from the
// replicas: ImageStats::error), as 32-bit float EXR, with `metadata` as header
// attributes. A .png path writes an sRGB preview of the mean instead. Throws
// InputError("output") on failure.
void write_image(const std::string& path, const TileBuffer& image, const ImageMetadata& metadata = {});

// Throw InputError("output") now, before a render, if write_image could not
// write this path (unknown type, missing directory).
void check_output_path(const std::string& path);

// Mean and variance of the mean per pixel, as floats, the way the EXR holds them.
struct ImageStats {
  int width = 0, height = 0;
  std::vector<float> rgb;       // 3 per pixel
  std::vector<float> variance;  // 3 per pixel
  std::vector<float> samples;   // 1 per pixel
  // 1 per pixel: the estimated standard error of the mean of the channel average
  // (R + G + B) / 3, sqrt(replica_variance), from the replicas' spread, which
  // holds under QMC where variance.R/G/B (independent samples assumed) does not.
  // The image's relMSE estimate is the mean over pixels of error^2 / (m^2 + eps)
  // (error_sums, the same replica_variance). 0 below 2 samples.
  std::vector<float> error;
};
ImageStats image_stats(const TileBuffer& image);
// Read an EXR written by write_image (used by tests and tools).
ImageStats read_exr(const std::string& path);

}  // namespace snell
