// jaxplan.Status codes (jaxplan/status.py), shared by the native kernels.

#ifndef JAXPLAN_NATIVE_STATUS_H_
#define JAXPLAN_NATIVE_STATUS_H_

#include <cstdint>

namespace jaxplan_native {

constexpr int32_t kOk = 0;
constexpr int32_t kNoPath = 1;
constexpr int32_t kInvalidInput = 2;
constexpr int32_t kOutOfSteps = 3;
constexpr int32_t kPathOverflow = 4;
constexpr int32_t kCollision = 5;
constexpr int32_t kStalled = 6;

}  // namespace jaxplan_native

#endif  // JAXPLAN_NATIVE_STATUS_H_
