// External potentials (ExternalPotential section): point mass, singular isothermal sphere,
// NFW halo, uniform acceleration. Each is off unless the scene asks; they add to the
// accelerations, the Potential field, the potential energy and the time-step criterion.
#pragma once

#include <array>

#include "engine/physics_module.h"
#include "scene/scene.h"

namespace banyan::gravity {

/// Acceleration and potential of one external potential at a point.
struct ExternalField {
  std::array<double, 3> acceleration{0, 0, 0};
  double potential = 0;
};

class ExternalPotential final : public engine::PhysicsModule {
 public:
  ExternalPotential(const scene::Scene& scene, particles::Particles& particles);
  std::string name() const override { return "external potential"; }
  void register_task_types(engine::TaskRegistry& registry) override;
  void add_tasks(engine::StepTasks& step) override;
  std::vector<std::string> task_type_names() const override { return {"external_gravity"}; }
  std::vector<particles::Field> fields_written_from_forces() const override {
    return {particles::Field::acceleration, particles::Field::potential};
  }
  std::vector<particles::Field> fields_of_owners_only() const override { return {particles::Field::potential}; }
  double max_timestep(const particles::ParticleStore& store, std::size_t i) const override;
  double potential_energy(const particles::Particles& particles) const override;

  /// Sum of the enabled potentials at position x.
  ExternalField field_at(const std::array<double, 3>& x) const;

 private:
  /// Adds the field to the active particles of one leaf cell.
  void apply_to_cell(const space::Cell& cell);

  particles::Particles& particles_;
  const space::Space* space_ = nullptr;
  timestep::IntegerTime ti_ = 0;
  engine::TaskTypeId task_type_ = 0;
  double G_;
  bool point_mass_, isothermal_, nfw_, constant_;
  double mass_, v_circ_, nfw_mass_, nfw_rs_, softening_, timestep_mult_;
  std::array<double, 3> centre_, g_;
};

}  // namespace banyan::gravity
