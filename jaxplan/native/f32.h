// The float32 arithmetic that the kernels share with the Python side, written once:
// jaxplan/_f32.py holds the JAX form of every formula here, with the same operations in the
// same order, so both sides give the same bits (the build passes -ffp-contract=off: a * b + c
// is never fused into one rounding).
//
// The formulas are templates over a lane type V: float (one value, with bool masks) or, in a
// translation unit that defines JAXPLAN_APF_LANES (apf_avx2.cc: 8, apf_avx512.cc: 16), a vector
// of that many floats with int32 masks. Every operation is IEEE-exact per lane (+, -, *, /, sqrt, min, max, abs,
// select); min / max keep std::min / std::max's operand order (what they return for NaN or
// signed zeros). Everything has internal linkage (an unnamed namespace) and nothing uses the
// standard library's inline templates, so no out-of-line copy built for AVX2 or AVX-512 can
// be shared with the baseline code by the linker.

#ifndef JAXPLAN_NATIVE_F32_H_
#define JAXPLAN_NATIVE_F32_H_

#include <cstdint>

#if defined(JAXPLAN_APF_LANES)
#include <immintrin.h>  // the vector forms' intrinsics (always inlined: no out-of-line copy)
#endif

#include "jaxplan_layout.h"  // generated from jaxplan/native/layout.py by the build

namespace {

using namespace jaxplan_native;  // NOLINT: the generated layout's constants

// ---- lane operations: one problem (float, bool) ----

inline float Min(float a, float b) { return b < a ? b : a; }  // std::min
inline float Max(float a, float b) { return a < b ? b : a; }  // std::max
inline float Sqrt(float x) { return __builtin_sqrtf(x); }
inline float Abs(float x) { return __builtin_fabsf(x); }
inline float Sel(bool m, float a, float b) { return m ? a : b; }
inline bool And(bool a, bool b) { return a && b; }
inline bool Or(bool a, bool b) { return a || b; }
inline bool Not(bool a) { return !a; }

template <class V>
struct Lane;  // V's mask type and constants

template <>
struct Lane<float> {
  using Mask = bool;
  static float K(float c) { return c; }
};

#ifdef JAXPLAN_APF_LANES
// ---- JAXPLAN_APF_LANES problems at once (GCC / Clang vector extensions), only in the
// translation unit of that width, compiled for its instruction set (apf_lanes.h) ----
#if JAXPLAN_APF_LANES != 8 && JAXPLAN_APF_LANES != 16
#error "JAXPLAN_APF_LANES must be 8 (AVX2) or 16 (AVX-512)"
#endif

constexpr int kLanes = JAXPLAN_APF_LANES;
typedef float FV __attribute__((vector_size(4 * JAXPLAN_APF_LANES)));
typedef int32_t IV __attribute__((vector_size(4 * JAXPLAN_APF_LANES)));

inline FV Min(FV a, FV b) { return b < a ? b : a; }
inline FV Max(FV a, FV b) { return a < b ? b : a; }
inline FV Abs(FV x) { return reinterpret_cast<FV>(reinterpret_cast<IV>(x) & 0x7fffffff); }
#if JAXPLAN_APF_LANES == 16
// AVX-512 keeps masks in mask registers: the selects and the masks' logic through intrinsics,
// so that the compiler never rebuilds a mask bit by bit from a vector (measured: GCC 12 did
// that for `m ? a : b` on the result of `&`)
inline FV Sqrt(FV x) { return _mm512_sqrt_ps(x); }
inline __mmask16 MaskBits(IV m) { return _mm512_movepi32_mask(reinterpret_cast<__m512i>(m)); }
inline IV MaskVec(__mmask16 k) { return reinterpret_cast<IV>(_mm512_movm_epi32(k)); }
inline FV Sel(IV m, FV a, FV b) { return _mm512_mask_blend_ps(MaskBits(m), b, a); }
inline IV And(IV a, IV b) { return MaskVec(_kand_mask16(MaskBits(a), MaskBits(b))); }
inline IV Or(IV a, IV b) { return MaskVec(_kor_mask16(MaskBits(a), MaskBits(b))); }
inline IV Not(IV a) { return MaskVec(_knot_mask16(MaskBits(a))); }
inline FV Floor(FV x) { return _mm512_floor_ps(x); }
inline IV Trunc(FV x) { return reinterpret_cast<IV>(_mm512_cvttps_epi32(x)); }  // INT32_MIN if out of range
#else
inline FV Sqrt(FV x) { return __builtin_ia32_sqrtps256(x); }
inline FV Sel(IV m, FV a, FV b) { return m ? a : b; }
inline IV And(IV a, IV b) { return a & b; }
inline IV Or(IV a, IV b) { return a | b; }
inline IV Not(IV a) { return ~a; }
inline FV Floor(FV x) { return _mm256_floor_ps(x); }
inline IV Trunc(FV x) { return reinterpret_cast<IV>(_mm256_cvttps_epi32(x)); }  // INT32_MIN if out of range
#endif
inline IV SelI(IV m, IV a, IV b) { return (m & a) | (~m & b); }
// convert.h's ToInt32 in lanes: XLA's float -> int32 (NaN -> 0, saturated)
inline IV ToInt32Lanes(FV x) {
  const IV big = x >= FV{} + 2147483648.0f;  // (-2^31 and below: Trunc gives INT32_MIN)
  const IV nan = x != x;
  return SelI(nan, IV{}, SelI(big, IV{} + 2147483647, Trunc(x)));
}
inline FV ToFloat(IV x) { return __builtin_convertvector(x, FV); }

template <>
struct Lane<FV> {
  using Mask = IV;
  static FV K(float c) {
    FV v = {};
    for (int i = 0; i < kLanes; ++i) v[i] = c;  // every lane exactly c (-0.0 and NaN included)
    return v;
  }
};
#endif

template <class V>
using MaskOf = typename Lane<V>::Mask;

template <class V>
inline V K(float c) {
  return Lane<V>::K(c);
}

// ---- the shared formulas, for either lane type ----

// jaxplan._f32.square_gap of one axis: the gap from x to [-0.5, 0.5]
template <class V>
inline V SquareGap(V x) {
  return x - Min(Max(x, K<V>(-0.5f)), K<V>(0.5f));
}

// sqrt(x^2 + y^2), each square rounded on its own (jaxplan._f32.norm)
template <class V>
inline V Norm(V x, V y) {
  const V a = x * x, b = y * y;
  return Sqrt(a + b);
}

// jaxplan._f32.turn_atan2: arctan2(y, x) for y >= 0, the same float32 operations in the same order
template <class V>
inline V TurnAtan2(V y, V x) {
  const V ax = Abs(x);
  const V hi = Max(ax, y), lo = Min(ax, y);
  const V a = lo / Sel(hi > K<V>(0.0f), hi, K<V>(1.0f));
  const MaskOf<V> big = a > K<V>(kTanPi8);
  const V u = Sel(big, (a - K<V>(1.0f)) / (a + K<V>(1.0f)), a);
  const V z = u * u;
  V poly = K<V>(kAtan[3]) * z + K<V>(kAtan[2]);  // -ffp-contract=off: each product rounded on its own
  poly = poly * z + K<V>(kAtan[1]);
  poly = poly * z + K<V>(kAtan[0]);
  const V uz = u * z;
  V r = u + uz * poly;
  r = Sel(big, r + K<V>(kPi4), r);
  r = Sel(y > ax, K<V>(kPi2) - r, r);
  r = Sel(x < K<V>(0.0f), K<V>(kPi) - r, r);
  return r;
}

// jaxplan._f32.menger: three-point curvature 4 * area / (|ab| |bc| |ca|), 0 for a degenerate
// triple (the rollouts' metric and jaxplan.path.menger_curvature)
template <class V>
inline V Menger(V a_r, V a_c, V b_r, V b_c, V c_r, V c_c) {
  const V ab_r = b_r - a_r, ab_c = b_c - a_c;
  const V bc_r = c_r - b_r, bc_c = c_c - b_c;
  const V ca_r = a_r - c_r, ca_c = a_c - c_c;
  const V x = ab_r * bc_c, y = ab_c * bc_r;
  const V cross = Abs(x - y);
  V den = Norm(ab_r, ab_c) * Norm(bc_r, bc_c);
  den = den * Norm(ca_r, ca_c);
  return Sel(den > K<V>(1e-12f), K<V>(2.0f) * cross / den, K<V>(0.0f));
}

}  // namespace

#endif  // JAXPLAN_NATIVE_F32_H_
