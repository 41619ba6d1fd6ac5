// XLA's conversions, for the kernels that must give the JAX code's bits where it converts.

#ifndef JAXPLAN_NATIVE_CONVERT_H_
#define JAXPLAN_NATIVE_CONVERT_H_

#include <cstdint>
#include <limits>

namespace jaxplan_native {

// XLA's float -> int32 conversion (`x.astype(jnp.int32)` on the CPU): NaN -> 0, saturated at
// the int32 range. A C++ cast of a NaN or of a value outside the range is undefined (x86 gives
// INT32_MIN for both).
inline int32_t ToInt32(float x) {
  if (!(x == x)) return 0;
  if (x >= 2147483648.0f) return std::numeric_limits<int32_t>::max();
  if (x <= -2147483648.0f) return std::numeric_limits<int32_t>::min();
  return static_cast<int32_t>(x);
}

}  // namespace jaxplan_native

#endif  // JAXPLAN_NATIVE_CONVERT_H_
