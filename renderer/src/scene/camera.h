// Pinhole perspective camera.
#pragma once

#include "core/math.h"
#include "scene/hit.h"

namespace snell {

class Camera {
 public:
  Camera() = default;
  Camera(Vec3 position, Vec3 look_at, Vec3 up, float fov_deg, int width, int height);
  // Ray through image position (x, y) in pixels, y down, (0, 0) the top-left corner.
  Ray generate(float x, float y) const {
    const float sx = (2.0f * x / float(width_) - 1.0f);
    const float sy = (1.0f - 2.0f * y / float(height_));
    return {position_, normalize(forward_ + right_ * sx + up_ * sy), kInf};
  }
  int width() const { return width_; }
  int height() const { return height_; }
  Vec3 position() const { return position_; }
  // The frame generate() uses, for vector code that repeats it.
  Vec3 forward() const { return forward_; }
  Vec3 right() const { return right_; }
  Vec3 up() const { return up_; }

 private:
  Vec3 position_, forward_, right_, up_;  // right_ and up_ span half the image plane at distance 1
  int width_ = 0, height_ = 0;
};

}  // namespace snell
