#include "embree/device.h"

#include <embree3/rtcore.h>

#include <cstdio>
#include <stdexcept>

namespace snell {

bool Device::on_memory(void* self, long bytes, bool) {
  static_cast<Device*>(self)->bytes_ += bytes;
  return true;
}

void Device::on_error(void*, int code, const char* message) {
  std::fprintf(stderr, "embree error %d: %s\n", code, message ? message : "");
}

Device::Device() {
  RTCDevice device = rtcNewDevice("verbose=0");
  if (!device) throw std::runtime_error("cannot create an Embree device");
  rtcSetDeviceErrorFunction(
      device, [](void* self, RTCError code, const char* message) { on_error(self, int(code), message); }, this);
  rtcSetDeviceMemoryMonitorFunction(
      device, [](void* self, ssize_t bytes, bool post) { return on_memory(self, long(bytes), post); }, this);
  handle_ = device;
}

Device::~Device() { rtcReleaseDevice(static_cast<RTCDevice>(handle_)); }

}  // namespace snell

namespace snell {
std::shared_ptr<Device> make_device() { return std::make_shared<Device>(); }
}  // namespace snell
