// The scene: validated parameters turned into the typed settings the run needs, and the set of
// physics modules switched on. Modules that are off get no fields, no tasks and no memory.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "scene/parameters.h"
#include "scene/units.h"

namespace banyan::scene {

enum class Boundary { periodic, open };

/// Physics modules a scene can switch on.
struct ModuleSet {
  bool hydro = false;
  bool self_gravity = false;
  bool external_potential = false;
  bool conduction = false;             ///< SPH artificial conduction
  /// SPH:time_dependent_conduction: each particle's alpha_D evolves (Borrow et al. 2022)
  bool time_dependent_conduction = false;
  bool time_dependent_viscosity = false;
  /// SPH:viscosity_switch shock_rate: alpha from the rate of change of div v (Cullen & Dehnen 2010)
  bool viscosity_shock_rate = false;
  /// Gravity:adaptive_softening: gas softened by its SPH kernel support (hydro and self-gravity on)
  bool adaptive_softening = false;
  bool gravity() const { return self_gravity || external_potential; }
};

/// Settings of the integer time-line and the integrator.
struct TimeSettings {
  double time_begin = 0, time_end = 1;
  double dt_min = 1e-10, dt_max = 1e-2;
  bool global_timestep = false;
};

struct Scene {
  Parameters params;
  UnitSystem units;
  PhysicalConstants constants;
  int dimension = 3;
  Boundary boundary = Boundary::periodic;
  /// Box side lengths; unused dimensions are 1. Zero until known (from the generator or IC file).
  std::array<double, 3> box_size{0, 0, 0};
  ModuleSet modules;
  TimeSettings time;
  /// Scheduler:cell_split_size, or its default: kCellSplitSizeSph with SPH, else
  /// kCellSplitSizeGravity.
  int cell_split_size = kCellSplitSizeSph;
  static constexpr int kCellSplitSizeSph = 32, kCellSplitSizeGravity = 256;

  /// Builds the scene from validated parameters; checks the cross-key rules
  /// (time_end > time_begin, dt_min <= dt_max, an IC source, ...). Throws InputError.
  static Scene from(Parameters params);
  /// Scene from a file with -P overrides.
  static Scene load(const std::string& file, const std::vector<std::string>& overrides = {});

  /// Sets the box (cubic side `side`, or per-dimension sizes) and records it in the parameters.
  void set_box(std::array<double, 3> sides);

  /// Human-readable names of the modules that are on, for the scene summary.
  std::vector<std::string> module_names() const;
};

}  // namespace banyan::scene
