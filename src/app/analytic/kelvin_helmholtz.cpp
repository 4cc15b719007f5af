#include "app/analytic/kelvin_helmholtz.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <stdexcept>

namespace banyan::app::analytic {

double kh_mode_amplitude(std::span<const double> x, std::span<const double> y, std::span<const double> vy,
                         std::span<const double> h) {
  if (y.size() != x.size() || vy.size() != x.size() || h.size() != x.size())
    throw std::invalid_argument("kh_mode_amplitude: x, y, v_y and h differ in length");
  constexpr double k = 4 * std::numbers::pi;
  double s = 0, c = 0, d = 0;
  for (std::size_t i = 0; i < x.size(); ++i) {
    const double yy = y[i] < 0.5 ? y[i] : 1 - y[i];
    const double w = h[i] * h[i] * std::exp(-k * std::fabs(yy - 0.25));
    s += vy[i] * w * std::sin(k * x[i]);
    c += vy[i] * w * std::cos(k * x[i]);
    d += w;
  }
  if (!(d > 0)) return std::numeric_limits<double>::quiet_NaN();
  return 2 * std::hypot(s / d, c / d);
}

const std::vector<std::pair<double, double>>& kh_reference_curve() {
  // The linearised equations about the initial state, integrated from the seed
  // (jobscripts/plot_kh.py), give the same curve within 2 % up to t = 0.9 and 3 % at t = 1
  // (non-linear saturation sets in after that); their fastest eigenmode grows at 2.84.
  static const std::vector<std::pair<double, double>> curve = {
      {0.0, 1.0000e-2}, {0.1, 8.9940e-3}, {0.2, 8.1746e-3}, {0.3, 8.3042e-3},
      {0.4, 8.3386e-3}, {0.5, 1.0501e-2}, {0.6, 1.4934e-2}, {0.7, 1.9360e-2},
      {0.8, 2.6907e-2}, {0.9, 3.6390e-2}, {1.0, 4.7485e-2}, {1.1, 6.1456e-2},
      {1.2, 7.9779e-2}, {1.3, 1.0010e-1}, {1.4, 1.2362e-1}, {1.5, 1.4795e-1}};
  return curve;
}

std::optional<double> kh_reference_mode(double t) {
  const auto& curve = kh_reference_curve();
  // A snapshot's time may sit a rounding error beyond the table's ends.
  constexpr double kSlack = 1e-9;
  if (!(t >= curve.front().first - kSlack && t <= curve.back().first + kSlack)) return std::nullopt;
  for (std::size_t i = 1; i < curve.size(); ++i) {
    if (t > curve[i].first + kSlack && i + 1 < curve.size()) continue;
    const auto [t0, m0] = curve[i - 1];
    const auto [t1, m1] = curve[i];
    const double f = std::clamp((t - t0) / (t1 - t0), 0.0, 1.0);
    return std::exp(std::log(m0) + f * (std::log(m1) - std::log(m0)));
  }
  return std::nullopt;
}

}  // namespace banyan::app::analytic
