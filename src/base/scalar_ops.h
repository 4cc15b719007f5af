// The arithmetic policy of the pair formulas. Every pair interaction (SPH density and force,
// gravity P2P and M2P) is an inline template over an `Ops` policy, written once:
// `ScalarOps<float|double>` serves the scalar reference, the tests and offload/;
// simd/ provides `HwyOps<D>` with the same member names over Highway vectors.
// Formulas use no branches on values: masks and select() only. The one exception is any(mask):
// a branch may skip work whose every lane select() would discard (e.g. the softening polynomial
// when no pair lies within the support), so the result is the same to the last bit.
#pragma once

#include <cmath>
#include <concepts>

namespace banyan {

template <class T>
struct ScalarOps {
  using V = T;     ///< number (or vector of numbers)
  using M = bool;  ///< mask (one per lane)

  static V set(double x) { return static_cast<T>(x); }
  static V zero() { return T(0); }
  static V add(V a, V b) { return a + b; }
  static V sub(V a, V b) { return a - b; }
  static V mul(V a, V b) { return a * b; }
  static V div(V a, V b) { return a / b; }
  static V neg(V a) { return -a; }
  /// a * b + c (fused where the build targets FMA hardware; without -mfma std::fma is a slow
  /// library call: 12 ns against 4 ns per gravity P2P pair, measured)
#ifdef __FMA__
  static V mul_add(V a, V b, V c) { return std::fma(a, b, c); }
  static V neg_mul_add(V a, V b, V c) { return std::fma(-a, b, c); }
#else
  static V mul_add(V a, V b, V c) { return a * b + c; }
  /// c - a * b
  static V neg_mul_add(V a, V b, V c) { return c - a * b; }
#endif
  static V sqrt(V a) { return std::sqrt(a); }
  /// 1 / sqrt(a), full precision
  static V rsqrt(V a) { return T(1) / std::sqrt(a); }
  static V abs(V a) { return std::fabs(a); }
  /// e^a (Highway's Exp on the SIMD targets: <= 1 ulp)
  static V exp(V a) { return std::exp(a); }
  static V min(V a, V b) { return std::fmin(a, b); }
  static V max(V a, V b) { return std::fmax(a, b); }
  static M lt(V a, V b) { return a < b; }
  static M le(V a, V b) { return a <= b; }
  static M gt(V a, V b) { return a > b; }
  static M eq(V a, V b) { return a == b; }
  static M mask_and(M a, M b) { return a && b; }
  static M mask_or(M a, M b) { return a || b; }
  static M mask_not(M a) { return !a; }
  /// true when some lane of m is set
  static bool any(M m) { return m; }
  /// m ? a : b
  static V select(M m, V a, V b) { return m ? a : b; }
  /// m ? a : 0
  static V if_then_zero_else(M m, V a) { return m ? T(0) : a; }
  static V if_then_else_zero(M m, V a) { return m ? a : T(0); }
};

/// What a pair formula may use of its policy (checked for ScalarOps here, HwyOps in simd/).
template <class Ops>
concept PairOps = requires(typename Ops::V a, typename Ops::M m) {
  { Ops::set(1.0) } -> std::same_as<typename Ops::V>;
  { Ops::mul_add(a, a, a) } -> std::same_as<typename Ops::V>;
  { Ops::neg_mul_add(a, a, a) } -> std::same_as<typename Ops::V>;
  { Ops::rsqrt(a) } -> std::same_as<typename Ops::V>;
  { Ops::sqrt(a) } -> std::same_as<typename Ops::V>;
  { Ops::select(m, a, a) } -> std::same_as<typename Ops::V>;
  { Ops::lt(a, a) } -> std::same_as<typename Ops::M>;
  { Ops::mask_and(m, m) } -> std::same_as<typename Ops::M>;
  { Ops::min(a, a) } -> std::same_as<typename Ops::V>;
  { Ops::max(a, a) } -> std::same_as<typename Ops::V>;
};
static_assert(PairOps<ScalarOps<float>> && PairOps<ScalarOps<double>>);

}  // namespace banyan
