// The Kelvin-Helmholtz mode of McNally, Lyra & Passy (2012, ApJS 201, 18): its amplitude
// estimator (eqs. 6-9) and their converged reference curve. A shear flow has no closed-form
// solution; this is the field's standard measure of how well a code grows the instability.
// Used by `banyan tradeoff`, the instability tests and jobscripts/plot_kh.py (through the
// Python module).
#pragma once

#include <optional>
#include <span>
#include <utility>
#include <vector>

namespace banyan::app::analytic {

/// M of McNally et al. (2012, eqs. 6-9) in the periodic unit box: with d(y) = exp(-4 pi
/// |y - 1/4|) for y < 1/2 and exp(-4 pi |(1 - y) - 1/4|) above (weights peaked on the two
/// interfaces),
///   s = sum v_y h^2 sin(4 pi x) d,  c = sum v_y h^2 cos(4 pi x) d,  D = sum h^2 d,
///   M = 2 sqrt((s/D)^2 + (c/D)^2).
/// h^2 is the particle's area up to a constant (h = eta (m/rho)^(1/2) in 2D), which cancels.
/// The scene's seed v_y = 0.01 sin(4 pi x) gives M = 0.01. The spans are of equal length.
double kh_mode_amplitude(std::span<const double> x, std::span<const double> y, std::span<const double> vy,
                         std::span<const double> h);

/// McNally et al.'s reference M(t) (their fig. 4: Pencil Code at 4096^2), read off the figure
/// every 0.1 in t from 0 to 1.5, as (t, M).
const std::vector<std::pair<double, double>>& kh_reference_curve();

/// The reference at time t, interpolated linearly in ln M between the tabulated times (the
/// mode grows exponentially between them); nullopt outside [0, 1.5].
std::optional<double> kh_reference_mode(double t);

}  // namespace banyan::app::analytic
