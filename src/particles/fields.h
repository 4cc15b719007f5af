// The one registry of particle fields: which exist, their HDF5 names (GADGET singular names,
// with SWIFT's and GADGET's alternatives accepted on reading), types, units and the module
// that owns them. A field whose module is off is never allocated.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "scene/scene.h"
#include "scene/units.h"

namespace banyan::particles {

/// Particle species, numbered as GADGET's PartTypeN groups.
enum class Species : int { gas = 0, collisionless = 1 };
inline constexpr int kSpeciesCount = 2;

enum class DataType : std::uint8_t { f64, f32, i64, u64, i8 };
std::size_t size_of(DataType t);

/// Who owns a field: allocated only when that module is on.
enum class Owner : std::uint8_t {
  always,
  hydro,
  gravity,
  hydro_tdv,
  hydro_tdv_shock_rate,  ///< SPH:time_dependent_viscosity with SPH:viscosity_switch shock_rate
  hydro_conduction,
  hydro_conduction_switch,  ///< SPH:conduction with SPH:time_dependent_conduction
  adaptive_softening
};

// X-macro-free single list: the enum order is the table order (checked at compile time).
enum class Field : std::uint8_t {
  coordinates,
  velocities,
  masses,
  particle_ids,
  time_bin,
  ti_begin,
  ti_end,
  acceleration,
  potential,
  smoothing_length,
  internal_energy,
  density,
  pressure,
  sound_speed,
  predicted_velocity,
  predicted_internal_energy,
  internal_energy_rate,
  density_dh,
  grad_h_term,
  velocity_divergence,
  velocity_curl,
  balsara_switch,
  signal_velocity,
  min_neighbour_bin,
  viscosity_alpha,
  softening_correction,
  conduction_alpha,
  internal_energy_laplacian,
  neighbour_viscosity_max,
  previous_velocity_divergence,
  count
};
inline constexpr std::size_t kFieldCount = static_cast<std::size_t>(Field::count);

struct FieldInfo {
  Field id;
  /// Dataset name in snapshots (GADGET singular form).
  std::string_view name;
  /// Other names accepted when reading initial conditions, separated by '|'.
  std::string_view aliases;
  DataType type;
  std::uint8_t components;
  Owner owner;
  /// Species mask: bit s set when species s carries the field.
  std::uint8_t species;
  bool in_snapshot;
  /// Read from initial conditions when present.
  bool in_ics;
  scene::UnitExponents units;
  std::string_view description;
};

/// The registry, indexed by Field.
std::span<const FieldInfo> field_table();
inline const FieldInfo& info(Field f) { return field_table()[static_cast<std::size_t>(f)]; }

/// Fields allocated for `species` when `modules` are on.
std::vector<Field> fields_for(Species species, const scene::ModuleSet& modules);

}  // namespace banyan::particles
