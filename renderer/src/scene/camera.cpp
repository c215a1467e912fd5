#include "scene/camera.h"

namespace snell {

Camera::Camera(Vec3 position, Vec3 look_at, Vec3 up, float fov_deg, int width, int height)
    : position_(position), width_(width), height_(height) {
  forward_ = normalize(look_at - position);
  const Vec3 right = normalize(cross(forward_, up));
  const Vec3 true_up = cross(right, forward_);
  const float half_height = std::tan(0.5f * fov_deg * kPi / 180.0f);
  const float half_width = half_height * float(width) / float(height);
  right_ = right * half_width;
  up_ = true_up * half_height;
}

}  // namespace snell
