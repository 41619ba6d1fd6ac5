// Lanes of a kernel call under vmap's "expand_dims": every input has the batch's R leading
// axes, of size 1 where it is not mapped, then its own trailing axes. Shared by the kernels
// that take one map per lane (astar.cc, close.cc).

#ifndef JAXPLAN_NATIVE_BROADCAST_H_
#define JAXPLAN_NATIVE_BROADCAST_H_

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace jaxplan_native {

// Offsets of one input's lanes under broadcasting of its R leading axes.
struct Broadcast {
  std::vector<int64_t> stride;  // per leading axis, 0 where the input's axis is 1
  int64_t elems = 1;            // elements per lane (the trailing axes)
};

// Checks `dims` (rank `rank`: the batch's R leading axes, then `trailing`) and fills `out`.
// `kernel` names the kernel in the error messages.
inline xla::ffi::Error MakeBroadcast(std::string_view kernel, std::string_view name,
                                     xla::ffi::AnyBuffer::Dimensions dims, size_t rank,
                                     const std::vector<int64_t>& batch, const std::vector<int64_t>& trailing,
                                     Broadcast* out) {
  const std::string what = "jaxplan native " + std::string(kernel) + ": " + std::string(name);
  const size_t r = batch.size();
  if (dims.size() != rank) {
    return xla::ffi::Error::InvalidArgument(what + " has rank " + std::to_string(dims.size()) + ", expected " +
                                            std::to_string(rank));
  }
  for (size_t i = 0; i < trailing.size(); ++i) {
    if (dims[r + i] != trailing[i]) return xla::ffi::Error::InvalidArgument(what + " has a wrong trailing shape");
  }
  out->elems = 1;
  for (int64_t t : trailing) out->elems *= t;
  out->stride.assign(r, 0);
  int64_t st = out->elems;
  for (size_t i = r; i-- > 0;) {
    if (dims[i] == batch[i]) {
      out->stride[i] = dims[i] == 1 ? 0 : st;
    } else if (dims[i] == 1) {
      out->stride[i] = 0;
    } else {
      return xla::ffi::Error::InvalidArgument(what + " does not broadcast to the batch shape");
    }
    st *= dims[i];
  }
  return xla::ffi::Error::Success();
}

// The number of lanes of a batch shape (1 for the unbatched call).
inline int64_t Lanes(const std::vector<int64_t>& batch) {
  int64_t lanes = 1;
  for (int64_t d : batch) lanes *= d;
  return lanes;
}

// The element offset of lane `lane` (row-major over the batch shape) in an input.
inline int64_t Offset(const Broadcast& b, const std::vector<int64_t>& batch, int64_t lane) {
  int64_t off = 0;
  for (size_t i = batch.size(); i-- > 0;) {
    const int64_t k = lane % batch[i];
    lane /= batch[i];
    off += k * b.stride[i];
  }
  return off;
}

}  // namespace jaxplan_native

#endif  // JAXPLAN_NATIVE_BROADCAST_H_
