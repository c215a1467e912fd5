#pragma once
#include "integrators/common.h"
namespace snell {
class PhotonMapper final : public Renderer {
 public:
  PhotonMapper(std::shared_ptr<const Scene> scene, const v1::Integrator& config) : Renderer(std::move(scene)), config_(config) {
    throw InputError("integrator", "pm is not available yet");
  }
  void render(const TileSpec&, TileBuffer&, v1::RenderStats&, int, const std::atomic<bool>*) override {}
  const v1::Integrator& config() const override { return config_; }
 private:
  v1::Integrator config_;
};
}  // namespace snell
