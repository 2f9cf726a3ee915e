// One process-wide Embree device, created on first use. Embree errors become
// std::runtime_error so they surface in Python as one clear line.
#pragma once

#include <embree3/rtcore.h>

namespace celhair {

RTCDevice embree_device();

}  // namespace celhair
