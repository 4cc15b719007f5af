#include "particles/fields.h"

#include <array>

namespace banyan::particles {
namespace {

constexpr std::uint8_t kGas = 1u << 0;
constexpr std::uint8_t kAll = (1u << 0) | (1u << 1);

// Unit exponents {mass, length, time, temperature}.
constexpr scene::UnitExponents kNone{0, 0, 0, 0};
constexpr scene::UnitExponents kLength{0, 1, 0, 0};
constexpr scene::UnitExponents kVelocity{0, 1, -1, 0};
constexpr scene::UnitExponents kMass{1, 0, 0, 0};
constexpr scene::UnitExponents kAcceleration{0, 1, -2, 0};
constexpr scene::UnitExponents kSpecificEnergy{0, 2, -2, 0};
constexpr scene::UnitExponents kDensity{1, -3, 0, 0};
constexpr scene::UnitExponents kPressure{1, -1, -2, 0};
constexpr scene::UnitExponents kSpecificEnergyRate{0, 2, -3, 0};
constexpr scene::UnitExponents kDensityPerLength{1, -4, 0, 0};
constexpr scene::UnitExponents kRate{0, 0, -1, 0};
constexpr scene::UnitExponents kPressureTerm{-1, 5, -2, 0};  // P / rho^2
constexpr scene::UnitExponents kLaplacianEnergy{0, 0, -2, 0};  // u / L^2

// clang-format off
constexpr std::array<FieldInfo, kFieldCount> kFields{{
  {Field::coordinates, "Coordinates", "Coordinate|Position|Positions", DataType::f64, 3, Owner::always, kAll, true, true, kLength, "Particle positions"},
  {Field::velocities, "Velocities", "Velocity", DataType::f64, 3, Owner::always, kAll, true, true, kVelocity, "Peculiar velocities"},
  {Field::masses, "Masses", "Mass", DataType::f64, 1, Owner::always, kAll, true, true, kMass, "Particle masses"},
  {Field::particle_ids, "ParticleIDs", "ParticleID|ParticleIDs", DataType::u64, 1, Owner::always, kAll, true, true, kNone, "Unique particle identifiers"},
  {Field::time_bin, "TimeBins", "TimeBin", DataType::i8, 1, Owner::always, kAll, true, false, kNone, "Time bin: dt = 2^bin time-line ticks"},
  {Field::ti_begin, "TimeBegin", "", DataType::i64, 1, Owner::always, kAll, false, false, kNone, "Tick at which the particle's current step began"},
  {Field::ti_end, "TimeEnd", "", DataType::i64, 1, Owner::always, kAll, false, false, kNone, "Tick at which the particle's current step ends (the time-step limiter may shorten it)"},
  {Field::acceleration, "Acceleration", "Accelerations", DataType::f64, 3, Owner::always, kAll, true, false, kAcceleration, "Total acceleration"},
  {Field::potential, "Potential", "Potentials", DataType::f64, 1, Owner::gravity, kAll, true, false, kSpecificEnergy, "Gravitational potential"},
  {Field::smoothing_length, "SmoothingLength", "SmoothingLengths", DataType::f64, 1, Owner::hydro, kGas, true, true, kLength, "SPH smoothing length h (kernel support = h times the kernel's support factor, see /Code)"},
  {Field::internal_energy, "InternalEnergy", "InternalEnergies", DataType::f64, 1, Owner::hydro, kGas, true, true, kSpecificEnergy, "Specific internal energy"},
  {Field::density, "Density", "Densities", DataType::f64, 1, Owner::hydro, kGas, true, true, kDensity, "SPH density"},
  {Field::pressure, "Pressure", "Pressures", DataType::f64, 1, Owner::hydro, kGas, true, false, kPressure, "Pressure from the equation of state"},
  {Field::sound_speed, "SoundSpeed", "SoundSpeeds", DataType::f64, 1, Owner::hydro, kGas, true, false, kVelocity, "Sound speed from the equation of state"},
  {Field::predicted_velocity, "PredictedVelocities", "", DataType::f64, 3, Owner::hydro, kGas, false, false, kVelocity, "Velocity predicted to the current time (v_half + a (t - t_mid))"},
  {Field::predicted_internal_energy, "PredictedInternalEnergy", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kSpecificEnergy, "Internal energy predicted to the current time"},
  {Field::internal_energy_rate, "InternalEnergyRate", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kSpecificEnergyRate, "du/dt from the SPH force loop"},
  {Field::density_dh, "DensityDh", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kDensityPerLength, "d rho / d h (grad-h term)"},
  {Field::grad_h_term, "GradHTerm", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kNone, "f = 1 / Omega of Springel & Hernquist (2002)"},
  {Field::velocity_divergence, "VelocityDivergences", "VelocityDivergence", DataType::f64, 1, Owner::hydro, kGas, true, false, kRate, "SPH estimate of div v"},
  {Field::velocity_curl, "VelocityCurl", "VelocityCurls", DataType::f64, 3, Owner::hydro, kGas, false, false, kRate, "SPH estimate of curl v"},
  {Field::balsara_switch, "BalsaraSwitch", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kNone, "Balsara (1995) switch |div v| / (|div v| + |curl v| + 1e-4 c/h)"},
  {Field::signal_velocity, "SignalVelocity", "", DataType::f64, 1, Owner::hydro, kGas, false, false, kVelocity, "Largest signal velocity to a neighbour (CFL condition)"},
  {Field::min_neighbour_bin, "MinNeighbourTimeBin", "", DataType::i8, 1, Owner::hydro, kGas, false, false, kNone, "Smallest time bin among the neighbours (time-step limiter)"},
  {Field::viscosity_alpha, "ViscosityParameters", "ViscosityParameter", DataType::f64, 1, Owner::hydro_tdv, kGas, true, false, kNone, "Time-dependent viscosity coefficient alpha (Morris & Monaghan 1997)"},
  {Field::softening_correction, "SofteningCorrection", "", DataType::f64, 1, Owner::adaptive_softening, kGas, false, false, kPressureTerm, "Adaptive softening: (G/2) zeta f, with zeta = (dH/drho) sum_j m_j dphi(r_ij, H)/dH, what the force loop adds to P f / rho^2 in the acceleration (Price & Monaghan 2007, eq. 27)"},
  {Field::conduction_alpha, "DiffusionParameters", "DiffusionParameter", DataType::f64, 1, Owner::hydro_conduction_switch, kGas, true, false, kNone, "Artificial conduction coefficient alpha_D of the SPHENIX switch (Borrow et al. 2022)"},
  {Field::internal_energy_laplacian, "LaplacianInternalEnergy", "", DataType::f64, 1, Owner::hydro_conduction_switch, kGas, false, false, kLaplacianEnergy, "sum_j m_j (u_i - u_j) dW_i/dr / (r rho_j) from the force loop: half the Brookshaw (1985) laplace u that drives alpha_D"},
  {Field::neighbour_viscosity_max, "MaxNeighbourViscosity", "", DataType::f64, 1, Owner::hydro_conduction_switch, kGas, false, false, kNone, "Largest alpha times Balsara switch among the neighbours in the force loop (the conduction switch's viscous limit)"},
  {Field::previous_velocity_divergence, "PreviousVelocityDivergence", "", DataType::f64, 1, Owner::hydro_tdv_shock_rate, kGas, false, false, kRate, "div v at the particle's previous step (the shock_rate viscosity switch's d(div v)/dt)"},
}};
// clang-format on

constexpr bool table_in_enum_order() {
  for (std::size_t i = 0; i < kFields.size(); ++i)
    if (static_cast<std::size_t>(kFields[i].id) != i) return false;
  return true;
}
static_assert(table_in_enum_order(), "field table must list fields in the order of enum Field");

bool owner_on(Owner o, const scene::ModuleSet& m) {
  switch (o) {
    case Owner::always: return true;
    case Owner::hydro: return m.hydro;
    case Owner::gravity: return m.gravity();
    case Owner::hydro_tdv: return m.hydro && m.time_dependent_viscosity;
    case Owner::hydro_tdv_shock_rate: return m.hydro && m.time_dependent_viscosity && m.viscosity_shock_rate;
    case Owner::hydro_conduction: return m.hydro && m.conduction;
    case Owner::hydro_conduction_switch: return m.hydro && m.conduction && m.time_dependent_conduction;
    case Owner::adaptive_softening: return m.adaptive_softening;
  }
  return false;
}

}  // namespace

std::size_t size_of(DataType t) {
  switch (t) {
    case DataType::f64: case DataType::i64: case DataType::u64: return 8;
    case DataType::f32: return 4;
    case DataType::i8: return 1;
  }
  return 0;
}

std::span<const FieldInfo> field_table() { return kFields; }

std::vector<Field> fields_for(Species species, const scene::ModuleSet& modules) {
  std::vector<Field> out;
  const std::uint8_t bit = 1u << static_cast<int>(species);
  for (const auto& f : kFields)
    if ((f.species & bit) && owner_on(f.owner, modules)) out.push_back(f.id);
  return out;
}

}  // namespace banyan::particles
