// Jeans (1902) instability of a uniform, isothermal, self-gravitating gas in a periodic cube: one
// sinusoidal density mode along x. Linear theory (Jeans 1902; Binney & Tremaine 2008, sec. 5.1):
// delta(t) = A cos(omega t) with omega^2 = c_s^2 k^2 - 4 pi G rho0 for k above k_J, and
// A cosh(gamma t), gamma^2 = -omega^2, below (the perturbation starts at rest).
#include <cmath>
#include <numbers>

#include "base/error.h"
#include "ics/problems.h"

namespace banyan::ics {

Problem make_jeans(const Options& o) {
  require_lattice(o, {Arrangement::cubic, Arrangement::glass});
  const double side = o.box_size.value_or(1.0);
  const std::int64_t n = o.n;
  const std::int64_t total = lattice_total(o, n, 3);
  constexpr double rho = 1;
  const double m = rho * side * side * side / static_cast<double>(total);
  const double cs = o.isothermal_sound_speed.value_or(1.0);
  const double u = cs * cs / (o.gamma - 1);
  const double k = 2 * std::numbers::pi / side;
  // rho0 / (dx/dx0) = rho0 / (1 - A cos k x0): the density 1 + A cos kx to first order in A.
  if (!(o.amplitude < 1)) throw InputError("InitialConditions:amplitude must be below 1 for generator jeans");
  const auto pos = block(o.lattice, 3, {side, side, side}, {n, n, n}, o.seed);
  Problem out;
  out.particles.reserve(pos.size());
  for (Vec3 p : pos) {
    const double x0 = p[0];
    p[0] = x0 - o.amplitude / k * std::sin(k * x0);
    p[0] -= side * std::floor(p[0] / side);
    const double local = rho * (1 + o.amplitude * std::cos(k * x0));
    out.particles.add(p, {0, 0, 0}, m, u, smoothing_guess(o, m, local, 3));
  }
  out.box = {{side, side, side}, 3};
  return out;
}

}  // namespace banyan::ics
