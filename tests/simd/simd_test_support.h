// The SIMD back end against the scalar reference: for every compiled target this CPU supports,
// each kernel of simd/kernels.h gives the scalar formula's answer within a rounding bound, on
// random, clustered and edge cases (r = 0, r at the support radius, one particle, counts that are
// not a multiple of the vector width, a target among its own neighbours).
//
// The bound. Both paths evaluate the same formula; per term they differ by a few roundings
// (fused against separate multiply-adds, 1/sqrt from a Newton step in float), and the sums are
// taken in another order (lanes, then a lane reduction). With u the unit roundoff of the type,
// n the number of terms and S = sum_k |term_k| (the condition of the sum),
//     |simd - scalar| <= C (n + kappa) u S,   C = 8
// (Higham 2002, Accuracy and Stability of Numerical Algorithms, eq. 4.4: a recursive sum of n
// terms has |error| <= (n-1) u S), plus the per-term error of the formula, kappa u |term|, where
// kappa is the formula's condition number: the sum of the absolute values of the parts that
// cancel. It matters where a kernel polynomial cancels: the Wendland C2 softening force
// 14 - 84u^2 + 140u^3 - 90u^4 + 21u^5 is 1 at u = 1 from parts summing to 349 (kappa = 400 for
// P2P); SPH kernels are evaluated in factored form, but dW/dh = -(d f + q f') cancels between
// its two parts (kappa = 32). The tests use S from the scalar terms.
//
// What the SIMD tests share: the bound's constants, running a check on every compiled target,
// and a clustered cloud of points.
#pragma once

#include <boost/test/unit_test.hpp>
#include <cstddef>
#include <limits>
#include <random>
#include <vector>

#include "base/aligned.h"
#include "simd/kernels.h"

namespace banyan::simd_test {

inline constexpr double kUlpsPerTerm = 8;
constexpr double kKappaP2P = 400, kKappaSph = 32;

template <class T>
double unit_roundoff() {
  return std::numeric_limits<T>::epsilon() / 2;
}

using simd::padded;

/// Runs `body(target_name)` once per compiled target that this CPU supports, then restores auto.
template <class F>
void for_each_target(F&& body) {
  simd::select_target("auto");
  const auto targets = simd::compiled_targets();
  BOOST_REQUIRE(!targets.empty());
  for (const auto& t : targets) {
    BOOST_TEST_CONTEXT("target " << t) {
      simd::select_target(t);
      BOOST_TEST(simd::dispatched_target() == t);
      body(t);
    }
  }
  simd::select_target("auto");
}

/// Points: a clustered cloud (Gaussian core inside a uniform halo) of n points in a box of side L.
struct Cloud {
  std::vector<double> x, y, z, m;
};
inline Cloud make_cloud(std::size_t n, double L, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5 * L, 0.5 * L), mass(0.5, 1.5);
  std::normal_distribution<double> g(0, 0.05 * L);
  Cloud c;
  for (std::size_t k = 0; k < n; ++k) {
    const bool core = k % 2 == 0;
    c.x.push_back(core ? g(rng) : u(rng));
    c.y.push_back(core ? g(rng) : u(rng));
    c.z.push_back(core ? g(rng) : u(rng));
    c.m.push_back(mass(rng) / double(n));
  }
  return c;
}

}  // namespace banyan::simd_test
