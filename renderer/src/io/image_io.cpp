// EXR and PNG files through OpenImageIO. This file includes no protobuf
// header on purpose (OpenImageIO's farmhash.h breaks them).
#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "snell/error.h"
#include "snell/image.h"

namespace snell {
namespace {

const std::vector<std::string> kChannels = {"R",          "G",          "B",       "variance.R",
                                            "variance.G", "variance.B", "samples", "error"};

float linear_to_srgb(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  return v <= 0.0031308f ? 12.92f * v : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

std::string lower_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

void write_exr(const std::string& path, const ImageStats& s, int x0, int y0, const ImageMetadata& metadata) {
  OIIO::ImageSpec spec(s.width, s.height, int(kChannels.size()), OIIO::TypeDesc::FLOAT);
  spec.x = x0;
  spec.y = y0;
  spec.channelnames = kChannels;
  spec.attribute("compression", "zip");
  for (const auto& [name, value] : metadata.numbers) spec.attribute(name, float(value));
  for (const auto& [name, value] : metadata.text) spec.attribute(name, value);
  std::vector<float> pixels(size_t(s.width) * s.height * kChannels.size());
  for (size_t i = 0; i < size_t(s.width) * s.height; ++i) {
    float* p = &pixels[i * kChannels.size()];
    for (int c = 0; c < 3; ++c) {
      p[c] = s.rgb[3 * i + c];
      p[3 + c] = s.variance[3 * i + c];
    }
    p[6] = s.samples[i];
    p[7] = s.error[i];
  }
  auto out = OIIO::ImageOutput::create(path);
  if (!out || !out->open(path, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()) || !out->close())
    throw InputError("output", "cannot write '" + path + "': " + (out ? out->geterror() : OIIO::geterror()));
}

void write_png(const std::string& path, const ImageStats& s) {
  OIIO::ImageSpec spec(s.width, s.height, 3, OIIO::TypeDesc::UINT8);
  std::vector<float> pixels(s.rgb.size());
  std::transform(s.rgb.begin(), s.rgb.end(), pixels.begin(), linear_to_srgb);
  auto out = OIIO::ImageOutput::create(path);
  if (!out || !out->open(path, spec) || !out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()) || !out->close())
    throw InputError("output", "cannot write '" + path + "': " + (out ? out->geterror() : OIIO::geterror()));
}

}  // namespace

ImageStats image_stats(const TileBuffer& image) {
  ImageStats s;
  s.width = image.rect().width;
  s.height = image.rect().height;
  const size_t n = size_t(s.width) * s.height;
  s.rgb.resize(3 * n);
  s.variance.resize(3 * n);
  s.samples.resize(n);
  s.error.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double count = image.samples()[i];
    s.samples[i] = float(count);
    s.error[i] = float(std::sqrt(replica_variance(&image.replica_sum()[kReplicas * i], image.samples()[i])));
    for (int c = 0; c < 3; ++c) {
      const double sum = image.sum()[3 * i + c], sq = image.sum_sq()[3 * i + c];
      const double mean = count > 0 ? sum / count : 0.0;
      // Variance of the mean, from the sample variance; unknown (0) below two samples.
      const double var = count > 1 ? std::max(0.0, (sq - sum * mean) / (count - 1)) / count : 0.0;
      s.rgb[3 * i + c] = float(mean);
      s.variance[3 * i + c] = float(var);
    }
  }
  return s;
}

void check_output_path(const std::string& path) {
  const std::string ext = lower_extension(path);
  if (ext != ".exr" && ext != ".png") throw InputError("output", "unsupported image type '" + ext + "' (use .exr or .png)");
  const auto dir = std::filesystem::path(path).parent_path();
  if (!dir.empty() && !std::filesystem::is_directory(dir))
    throw InputError("output", "directory '" + dir.string() + "' does not exist");
}

void write_image(const std::string& path, const TileBuffer& image, const ImageMetadata& metadata) {
  const ImageStats s = image_stats(image);
  const std::string ext = lower_extension(path);
  if (ext == ".exr") return write_exr(path, s, image.rect().x, image.rect().y, metadata);
  if (ext == ".png") return write_png(path, s);
  throw InputError("output", "unsupported image type '" + ext + "' (use .exr or .png)");
}

ImageStats read_exr(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw InputError("input", "cannot read '" + path + "': " + OIIO::geterror());
  const OIIO::ImageSpec& spec = in->spec();
  ImageStats s;
  s.width = spec.width;
  s.height = spec.height;
  const size_t n = size_t(s.width) * s.height;
  std::vector<float> pixels(n * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, pixels.data()))
    throw InputError("input", "cannot read '" + path + "': " + in->geterror());
  auto channel = [&](const std::string& name) {
    for (int c = 0; c < spec.nchannels; ++c)
      if (spec.channelnames[c] == name) return c;
    return -1;
  };
  s.rgb.resize(3 * n);
  s.variance.resize(3 * n);
  s.samples.resize(n);
  s.error.resize(n);
  const int idx[8] = {channel("R"),          channel("G"),          channel("B"),       channel("variance.R"),
                      channel("variance.G"), channel("variance.B"), channel("samples"), channel("error")};
  for (size_t i = 0; i < n; ++i) {
    const float* p = &pixels[i * spec.nchannels];
    for (int c = 0; c < 3; ++c) {
      s.rgb[3 * i + c] = idx[c] >= 0 ? p[idx[c]] : 0;
      s.variance[3 * i + c] = idx[3 + c] >= 0 ? p[idx[3 + c]] : 0;
    }
    s.samples[i] = idx[6] >= 0 ? p[idx[6]] : 0;
    s.error[i] = idx[7] >= 0 ? p[idx[7]] : 0;
  }
  return s;
}

}  // namespace snell
