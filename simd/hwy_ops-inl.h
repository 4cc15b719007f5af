// HwyOps<D>: the Ops policy of the pair formulas (base/scalar_ops.h) over Highway vectors of
// the descriptor D, with the same member names as ScalarOps, so every formula written for the
// scalar reference compiles unchanged for each SIMD target.
//
// Accuracy contract: every member is correctly rounded per lane except
//  - rsqrt: double lanes (and the SCALAR/EMU128 targets) 1/sqrt(a) (two roundings, <= 1 ulp);
//    float lanes of the SIMD targets one Newton-Raphson
//    step on the hardware estimate (AVX-512 rsqrt14: rel. error 2^-14 before, a few ulp after;
//    SSE4/AVX2 rsqrtps: 1.5 * 2^-12 before, <= 4 ulp after; tests/simd measure it);
//  - exp: Highway's contrib Exp, <= 1 ulp;
//  - mul_add / neg_mul_add: fused on targets with FMA (one rounding), separate otherwise.
//
// Loops that call the formulas are HWY_FLATTEN: the formula templates are defined outside the
// per-target code, so every call must be inlined into the target-attributed loop (an out-of-line
// copy without the target attribute cannot take the vectors; GCC 12 stops with an internal error).
//
// Per-target include guard (Highway's pattern for code shared across targets).
#if defined(BANYAN_SIMD_HWY_OPS_INL_H_) == defined(HWY_TARGET_TOGGLE)
#ifdef BANYAN_SIMD_HWY_OPS_INL_H_
#undef BANYAN_SIMD_HWY_OPS_INL_H_
#else
#define BANYAN_SIMD_HWY_OPS_INL_H_
#endif

#include <hwy/contrib/math/math-inl.h>
#include <hwy/highway.h>

#include <type_traits>

#include "base/scalar_ops.h"

HWY_BEFORE_NAMESPACE();
namespace banyan::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

template <class D>
struct HwyOps {
  using T = hn::TFromD<D>;
  using V = hn::Vec<D>;
  using M = hn::Mask<D>;

  static V set(double x) { return hn::Set(D(), static_cast<T>(x)); }
  static V zero() { return hn::Zero(D()); }
  static V add(V a, V b) { return hn::Add(a, b); }
  static V sub(V a, V b) { return hn::Sub(a, b); }
  static V mul(V a, V b) { return hn::Mul(a, b); }
  static V div(V a, V b) { return hn::Div(a, b); }
  static V neg(V a) { return hn::Neg(a); }
  static V mul_add(V a, V b, V c) { return hn::MulAdd(a, b, c); }
  /// c - a * b
  static V neg_mul_add(V a, V b, V c) { return hn::NegMulAdd(a, b, c); }
  static V sqrt(V a) { return hn::Sqrt(a); }
  /// 1 / sqrt(a), see the accuracy contract above.
  static V rsqrt(V a) {
#if HWY_TARGET != HWY_SCALAR && HWY_TARGET != HWY_EMU128
    // (HWY_SCALAR's estimate is a bit trick of 2e-3 accuracy: those targets divide.)
    if constexpr (std::is_same_v<T, float>) {
      const V y = hn::ApproximateReciprocalSqrt(a);
      // (y / 2) (3 - (a y) y): four operations, one of them fused
      const V three_minus_ay2 = hn::NegMulAdd(hn::Mul(a, y), y, hn::Set(D(), 3.0f));
      return hn::Mul(hn::Mul(hn::Set(D(), 0.5f), y), three_minus_ay2);
    }
#endif
    return hn::Div(hn::Set(D(), T(1)), hn::Sqrt(a));
  }
  static V abs(V a) { return hn::Abs(a); }
  /// e^a, <= 1 ulp (Highway's contrib Exp; 0 below its range, as std::exp underflows)
  static V exp(V a) { return hn::Exp(D(), a); }
  static V min(V a, V b) { return hn::Min(a, b); }
  static V max(V a, V b) { return hn::Max(a, b); }
  static M lt(V a, V b) { return hn::Lt(a, b); }
  static M le(V a, V b) { return hn::Le(a, b); }
  static M gt(V a, V b) { return hn::Gt(a, b); }
  static M eq(V a, V b) { return hn::Eq(a, b); }
  static M mask_and(M a, M b) { return hn::And(a, b); }
  static M mask_or(M a, M b) { return hn::Or(a, b); }
  static M mask_not(M a) { return hn::Not(a); }
  /// true when some lane of m is set (a branch on it only skips work select() would discard)
  static bool any(M m) { return !hn::AllFalse(D(), m); }
  /// m ? a : b
  static V select(M m, V a, V b) { return hn::IfThenElse(m, a, b); }
  /// m ? 0 : a
  static V if_then_zero_else(M m, V a) { return hn::IfThenZeroElse(m, a); }
  /// m ? a : 0
  static V if_then_else_zero(M m, V a) { return hn::IfThenElseZero(m, a); }
};

}  // namespace HWY_NAMESPACE
}  // namespace banyan::simd
HWY_AFTER_NAMESPACE();

#endif  // BANYAN_SIMD_HWY_OPS_INL_H_
