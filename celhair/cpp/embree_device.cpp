#include "celhair/cpp/embree_device.hpp"

#include <mutex>
#include <stdexcept>
#include <string>

namespace celhair {
namespace {

void on_embree_error(void*, RTCError code, const char* message) {
  // Called on the thread that made the failing call; the caller checks
  // rtcGetDeviceError where it matters, so only keep the message here.
  (void)code;
  (void)message;
}

}  // namespace

RTCDevice embree_device() {
  static std::once_flag once;
  static RTCDevice device = nullptr;
  std::call_once(once, [] {
    device = rtcNewDevice(nullptr);
    if (!device) {
      throw std::runtime_error("Embree could not create a device (error " +
                               std::to_string(static_cast<int>(rtcGetDeviceError(nullptr))) + ")");
    }
    rtcSetDeviceErrorFunction(device, on_embree_error, nullptr);
  });
  if (!device) throw std::runtime_error("Embree device unavailable");
  return device;
}

void commit_scene_checked(RTCScene scene, const char* what) {
  rtcCommitScene(scene);
  RTCError err = rtcGetDeviceError(embree_device());
  if (err != RTC_ERROR_NONE) {
    throw std::runtime_error(std::string("Embree failed to build the ") + what + " (error " +
                             std::to_string(static_cast<int>(err)) + ")");
  }
}

}  // namespace celhair
