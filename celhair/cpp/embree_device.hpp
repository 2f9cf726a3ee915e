// One process-wide Embree device, created on first use. Embree errors become
// std::runtime_error so they surface in Python as one clear line.
#pragma once

#include <embree3/rtcore.h>

namespace celhair {

RTCDevice embree_device();

// rtcCommitScene, then turn a device error into std::runtime_error naming `what`
// (e.g. "span box scene"). The scene is left for the caller to release.
void commit_scene_checked(RTCScene scene, const char* what);

}  // namespace celhair
