// RAII wrapper of an Embree device. This folder is the only place that
// includes Embree; nothing outside it sees an RTC type.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>

namespace snell {

class Device {
 public:
  Device();
  ~Device();
  Device(const Device&) = delete;
  Device& operator=(const Device&) = delete;

  // Bytes Embree holds right now on this device (its memory monitor).
  int64_t bytes_in_use() const { return bytes_.load(); }
  // Builds on one device are serialised, so the memory they add can be
  // attributed to the scene being built.
  std::mutex& build_mutex() { return build_mutex_; }
  void* handle() const { return handle_; }  // RTCDevice

 private:
  static bool on_memory(void* self, long bytes, bool post);
  static void on_error(void* self, int code, const char* message);
  void* handle_ = nullptr;
  std::atomic<int64_t> bytes_{0};
  std::mutex build_mutex_;
};

}  // namespace snell
