// Self-gravity: the physics module that runs the gravity tree (gravity/gravity_tree.h) as tasks.
//  - Phase 1 (add_pre_force_tasks, after the drift): one "grav_multipoles" task per non-empty
//    top-level cell gathers its particles and builds its cells' multipoles bottom-up
//    (Gravity:solver direct: "grav_gather", the gathering only).
//  - Phase 2 (add_tasks): one "grav_walk" task per active leaf ("grav_direct": the O(N^2) sum over
//    all particles) between the engine's forces_begin and forces_end of that leaf; it writes the
//    acceleration and potential of the leaf's active particles only, and locks the leaf as the SPH
//    force tasks do, so that modules accumulating into the same particles never race.
//  - Time-step: the acceleration criterion dt = sqrt(2 eta epsilon / |a|) (Springel 2005, MNRAS 364,
//    1105, eq. 34), Gravity:eta and epsilon = Gravity:softening_length, for both species (adaptive
//    softening: a gas particle's Plummer-equivalent length, its kernel support / 2.8 or / 3). With
//    epsilon = 0 the criterion has no length scale and sets no limit (TimeIntegration:dt_max does).
// Several ranks: the tree solver builds the local top cells only and the engine exchanges the
// rest (top_cell_data(): every top-level multipole, the foreign top cells a local walk may open
// whole); the direct sum holds a copy of every particle on every rank.
// Periodic boxes (Scene:boundary periodic): TreePM. Phase 1's builds also assign their top cell's
// particles to the mesh (gravity/mesh.h, the mass in fixed point: any order, the same sums);
// between the graphs the engine sums the ranks' meshes (combine_across_ranks); in phase 2 the
// "grav_mesh" task transforms it and four "grav_mesh_field" tasks (phi, a_x, a_y, a_z) transform
// back, at once, before the walks (joined by "grav_mesh_ready"), which sum the short-range force
// and add the mesh's long-range one (gravity/gravity_tree.h).
// Adaptive softening (Gravity:adaptive_softening): the gas softening is the SPH kernel support,
// so each build follows the SPH ghosts of its top cell's leaves (StepTasks::leaf_settled); the
// SPH force loop adds the correction terms (hydro/sph_interactions.h, gravity/softening.h).
#pragma once

#include "engine/physics_module.h"
#include "gravity/external_potential.h"
#include "gravity/gravity_tree.h"
#include "scene/scene.h"
#include "timestep/timeline.h"

namespace banyan::gravity {

class SelfGravity final : public engine::PhysicsModule {
 public:
  SelfGravity(const scene::Scene& scene, particles::Particles& particles, const timestep::TimeLine& timeline,
              const ExternalPotential* external);
  std::string name() const override { return "self-gravity"; }
  void register_task_types(engine::TaskRegistry& registry) override;
  void add_pre_force_tasks(engine::StepTasks& step) override;
  void add_tasks(engine::StepTasks& step) override;
  std::vector<std::string> task_type_names() const override;
  double max_timestep(const particles::ParticleStore& store, std::size_t i) const override;
  /// (1/2) sum m_i (phi_i - phi_ext(x_i)): the Potential field holds self-gravity plus the external
  /// potential; inactive particles' potentials date from their last active step.
  double potential_energy(const particles::Particles& particles) const override;
  void on_rebuild(const space::Space& space) override;
  /// Periodic runs: the mesh's mass unit from every rank's particles.
  void prepare_across_ranks(const engine::RankReducer& reducer) override;
  /// Periodic runs: the mass meshes of the ranks summed (before the "grav_mesh" FFTs).
  void combine_across_ranks(const engine::RankReducer& reducer) override;
  bool reads_every_cell() const override { return true; }
  /// Gravity:theta and Gravity:max_relative_error may change between steps: the next walks
  /// use them (the tree is laid out again at the next step).
  void on_parameters_changed(const scene::Scene& scene) override { tree_.set_settings(GravitySettings::from(scene)); }
  /// The direct sum reads every particle; the tree reads the foreign top cells through
  /// top_cell_data() instead.
  bool replicates_particles() const override { return tree_.settings().solver == Solver::direct; }
  domain::TopCellData* top_cell_data() override { return replicates_particles() ? nullptr : &exchange_; }
  /// The walks' accelerations and potentials.
  std::vector<particles::Field> fields_written_from_forces() const override {
    return {particles::Field::acceleration, particles::Field::potential};
  }
  /// The potential is an output of the owner's walks.
  std::vector<particles::Field> fields_of_owners_only() const override { return {particles::Field::potential}; }
  /// The direct sum reads the positions and masses of every particle, drifted on its owner.
  std::vector<particles::Field> fields_read_across_cells(engine::CrossRead phase) const override {
    if (phase == engine::CrossRead::forces && replicates_particles())
      return {particles::Field::coordinates, particles::Field::masses};
    return {};
  }

  /// The solver (tests, benchmarks).
  const GravityTree& tree() const { return tree_; }

 private:
  particles::Particles& particles_;
  const ExternalPotential* external_;
  GravityTree tree_;
  double eta_;
  const space::Space* space_ = nullptr;
  timestep::IntegerTime ti_ = 0;
  /// Adaptive opening: the first step's |a| comes from a geometric walk (GravityTree::seed_leaf).
  bool seeds() const;
  /// Tree solver on several ranks: foreign top cells arrive whole and are built here.
  bool fetches_foreign() const;
  engine::TaskTypeId build_type_ = 0, force_type_ = 0, seed_type_ = 0, foreign_type_ = 0, foreign_ready_type_ = 0,
                     mesh_type_ = 0, mesh_field_type_ = 0, mesh_ready_type_ = 0;
  double cells_weight(space::CellIndex top) const { return double(tree_.particles_in(top)); }
  /// The tree's top cells as the engine exchanges them between ranks.
  struct Exchange final : domain::TopCellData {
    SelfGravity& g;
    explicit Exchange(SelfGravity& owner) : g(owner) {}
    void begin_exchange() override { g.tree_.begin_foreign(); }
    bool pack_summary(std::size_t top, std::vector<std::byte>& out) const override {
      return g.tree_.pack_summary(space::CellIndex(top), out);
    }
    void unpack_summary(std::size_t top, std::span<const std::byte> in) override {
      g.tree_.unpack_summary(space::CellIndex(top), in);
    }
    bool needs(std::size_t source, std::size_t target) const override {
      return g.tree_.needs(space::CellIndex(source), space::CellIndex(target));
    }
    std::function<bool(std::size_t)> needed_by(std::span<const std::size_t> targets) const override {
      auto test = g.tree_.needed_by(targets);
      return [test = std::move(test)](std::size_t source) { return test(space::CellIndex(source)); };
    }
    void pack_whole(std::size_t top, std::vector<std::byte>& out) const override {
      g.tree_.pack_whole(*g.space_, space::CellIndex(top), out);
    }
    void unpack_whole(std::size_t top, std::span<const std::byte> in) override {
      g.tree_.unpack_whole(space::CellIndex(top), in);
    }
  } exchange_{*this};
};

}  // namespace banyan::gravity
