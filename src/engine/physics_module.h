// The interface every physics module (SPH, self-gravity, external potentials) implements.
// The engine holds only the modules a scene switches on: a module that is off registers no
// task types, adds no tasks and allocates no fields.
//
// Each step the engine builds task graphs. For every local leaf cell holding active particles
// the force graph has `init_forces` (zeroes what the modules accumulate) and `kick2` (closing
// half kick), followed by `timestep`; the next graph has `kick1`. A module adds its tasks between
// them: each of its tasks that writes the particles of leaf L depends on forces_begin[L] and
// precedes forces_end[L].
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "domain/top_exchange.h"
#include "engine/task_graph.h"
#include "particles/particle_store.h"
#include "space/space.h"
#include "timestep/timeline.h"

namespace banyan::engine {

/// True when particle i of `store` ends its step at tick ti (its forces are due).
inline bool is_active(const particles::ParticleStore& store, std::size_t i, timestep::IntegerTime ti) {
  return store.data<std::int64_t>(particles::Field::ti_end)[i] == ti;
}

/// What a module sees while adding its tasks to a step's graph.
struct StepTasks {
  TaskGraph& graph;
  const space::Space& space;
  /// The tick at which the active particles' forces are computed.
  timestep::IntegerTime ti;
  /// This rank's leaf cells holding active particles: the module's tasks are for these.
  std::span<const space::CellIndex> active_leaves;
  /// Per cell index: 1 when the cell (leaf or not) holds active particles, proxies included (a
  /// local cell beside an active proxy is read by the proxy's owner). A task writes only
  /// local cells (space.is_local): a proxy's results are computed by its owner.
  std::span<const std::uint8_t> cell_active;
  /// The active proxy leaves (foreign leaves holding particles whose step ends now), in the
  /// order of the space's leaves.
  std::span<const space::CellIndex> active_proxies;
  /// Per cell index: the engine's task after which the leaf's force accumulators are zeroed
  /// (-1 for cells that are not active leaves). An active proxy has one too (its modules'
  /// init_particle updates are read by the tasks of its local neighbours) but no forces_end:
  /// a task reads it after forces_begin and writes nothing of it.
  std::span<const TaskId> forces_begin;
  /// Per cell index: the engine's task that consumes the leaf's forces (the closing kick).
  std::span<const TaskId> forces_end;
  /// Per cell index: the leaf's time-step task (after forces_end; force graph only) and its
  /// opening kick (add_post_timestep_tasks only; -1 elsewhere).
  std::span<const TaskId> timestep_done;
  std::span<const TaskId> kick1_begin;
  /// True with global time-steps (every particle on one bin).
  bool global_timestep = false;
  /// Per cell index: a task that moves, kicks or re-bins particles of a leaf that is not active
  /// (the time-step limiter's wake-up) sets the leaf's byte: the engine measures it again.
  std::span<std::uint8_t> particles_changed = {};
  /// Per cell index (force and post-timestep graphs, several ranks): for a proxy leaf, the task
  /// that receives its owner's values of the fields this graph's tasks read (a task reading it
  /// depends on it); -1 for local cells; empty when they came before the graph.
  std::span<const TaskId> proxy_ready = {};
  /// Pre-force graph only: per cell index, the task after which a module's pre-force tasks have
  /// finished writing the leaf's particles (the SPH ghost: smoothing lengths), for a module that
  /// reads them in the same graph (self-gravity with adaptive softening) to depend on; -1 where
  /// none. Modules add their tasks in the engine's order, hydro first.
  std::span<TaskId> leaf_settled = {};
  /// The pairs of the step's last drift (Engine::drift_for_step: leaf_pairs of the largest
  /// neighbour_search_factor, active cells): every leaf pair the step's graphs read is among
  /// them (Space::pairs_among selects a module's); empty where none was made (fall back to
  /// Space::leaf_pairs).
  std::span<const space::CellPair> candidate_pairs = {};
};

/// The phases of a step after which the proxies (copies of other ranks' cells) are brought up
/// to their owners' values, by what the next phase reads of them.
enum class CrossRead {
  forces,   ///< the force graph, after the density pass (add_tasks' tasks)
  wake_up,  ///< add_post_timestep_tasks' tasks, after the force graph
};

/// What the engine gives a module to combine values over the ranks of a run (MPI_Allreduce in
/// place; nothing on one rank). Collective: every rank makes the same calls in the same order.
class RankReducer {
 public:
  virtual ~RankReducer() = default;
  /// Integer sums: exact, so the same bits whatever the number of ranks.
  virtual void sum(std::span<std::int64_t> values) const = 0;
  virtual void max(std::span<double> values) const = 0;
};

class PhysicsModule {
 public:
  virtual ~PhysicsModule() = default;
  /// Short name for logs and the scene summary.
  virtual std::string name() const = 0;
  /// Registers this module's task types (once, at start-up).
  virtual void register_task_types(TaskRegistry& registry) = 0;
  /// Adds this step's tasks (only for active cells).
  virtual void add_tasks(StepTasks& step) = 0;
  /// Tasks that must run, and finish, before any force task: e.g. the SPH density loop and the
  /// smoothing-length iteration. They go into a graph of their own, run before add_tasks'.
  /// `step.forces_begin` holds the init tasks there; forces_end and the rest are empty.
  virtual void add_pre_force_tasks(StepTasks& step) { (void)step; }
  /// Tasks that read the new time bins of neighbours, of every rank (the time-step limiter's
  /// wake-up): a graph of their own after the force graph, once the bins of the proxies are
  /// their owners'. Only the opening kicks are there: each task that writes leaf L precedes
  /// `step.kick1_begin[L]`; forces_begin, forces_end and timestep_done are empty.
  virtual void add_post_timestep_tasks(StepTasks& step) { (void)step; }
  /// After the pre-force graph: true when it must run again (e.g. smoothing lengths grew
  /// beyond the neighbour search radius the cell pairs were built with).
  virtual bool pre_force_needs_rerun() { return false; }
  /// Drift of a cell's particles by dt to tick ti, beyond positions (e.g. predicted density,
  /// smoothing length, pressure and velocity of gas). Called by the engine's drift task.
  virtual void drift_cell(const space::Cell& cell, double dt, timestep::IntegerTime ti) {
    (void)cell, (void)dt, (void)ti;
  }
  /// Kicks this module's own variables of particle i (e.g. internal energy) by half_dt:
  /// `closing` for the second half of the step that ends now (after its forces), else the
  /// opening half of the next.
  virtual void kick_particle(particles::ParticleStore& store, std::size_t i, double half_dt, bool closing) const {
    (void)store, (void)i, (void)half_dt, (void)closing;
  }
  /// Names of the task types this module creates (for the scene summary).
  virtual std::vector<std::string> task_type_names() const = 0;
  /// Zeroes this module's accumulators of particle i (called by init_forces).
  virtual void init_particle(particles::ParticleStore& store, std::size_t i) const { (void)store, (void)i; }
  /// Largest time-step this module allows particle i of `store` (+inf: no limit).
  virtual double max_timestep(const particles::ParticleStore& store, std::size_t i) const = 0;
  /// This module's potential energy of the whole system (0 if none).
  virtual double potential_energy(const particles::Particles& particles) const = 0;
  /// Search radius of a gas particle in units of its smoothing length (0: no neighbour search).
  virtual double kernel_support_factor() const { return 0; }
  /// The smoothing kernel's name (SPH:kernel), which snapshots record with the support factor
  /// for their readers; empty for a module without one.
  virtual std::string_view kernel_name() const { return {}; }
  // Drift on demand: a step drifts its active leaves and the leaves its tasks read besides.
  /// True when this module's tasks read every particle each step (a gravity tree): every leaf
  /// is drifted then.
  virtual bool reads_every_cell() const { return false; }
  /// True when this module's tasks read every particle of every rank (a direct sum): every rank
  /// then holds a copy of every particle, brought up to date as the proxies are.
  virtual bool replicates_particles() const { return false; }
  /// Per-top-cell data of this module that other ranks read whole (a gravity tree), exchanged
  /// by the engine after the pre-force graph (domain/top_exchange.h); nullptr: none.
  virtual domain::TopCellData* top_cell_data() { return nullptr; }
  /// Radius, in units of a cell's h_max, within which this module's tasks read the particles
  /// of other cells (SPH: the density loop's search radius); 0: none beyond the active leaves.
  virtual double neighbour_search_factor() const { return 0; }
  /// Largest factor one drift can grow a smoothing length by (bounds h in cells not drifted).
  virtual double smoothing_length_growth_bound() const { return 1; }
  /// The fields this module writes of the step's active particles from the force graph on
  /// (its per-particle updates, force tasks, kicks, time-steps, limiter). At the step's end the
  /// proxies' active particles are sent without the force phase's fields that nothing wrote
  /// since (the receiver has those from the mid-step sync or its own drift): a field written
  /// but not listed leaves a proxy stale, which the 1-and-N-rank bitwise tests find.
  virtual std::vector<particles::Field> fields_written_from_forces() const { return {}; }
  /// The fields this module's pre-force tasks write of the step's active particles on their
  /// owner alone (the density loop's results: h, ρ, P, ...). The drift, and the init tasks a
  /// rank runs for its active proxies too, give a proxy the same values as its owner's, so the
  /// mid-step sync before the forces sends of the force phase's fields only these (and the
  /// wake-up's sync only what the force graph wrote): a field written but not listed leaves a
  /// proxy stale, which the 1-and-N-rank bitwise tests find.
  virtual std::vector<particles::Field> fields_written_before_forces() const { return {}; }
  /// The fields of this module that no task reads of another rank's particle, nor of a proxy
  /// (sums and outputs of a particle's own loop, kept by its owner): the step end's sync leaves
  /// them out. One read across ranks but listed here leaves a proxy stale, which the 1-and-N-rank
  /// bitwise tests find.
  virtual std::vector<particles::Field> fields_of_owners_only() const { return {}; }
  /// Of fields_written_from_forces, those only init_particle writes (per-step updates, e.g. a
  /// viscosity switch): the init tasks a rank runs for its active proxies make them as their
  /// owner does, so the step end's sync leaves them out of the active particles. One written
  /// later in the step but listed here leaves a proxy stale, which the 1-and-N-rank bitwise
  /// tests find.
  virtual std::vector<particles::Field> fields_of_init() const { return {}; }
  /// The fields kick_particle writes when it reads nothing a proxy lacks (e.g. u from its rate):
  /// a rank then replays the kicks of its active proxies as their owners give them, and the
  /// step end's sync leaves these out of the active particles. Empty (the kicked fields travel)
  /// where the kick reads a field of the owner's alone.
  virtual std::vector<particles::Field> fields_of_kick() const { return {}; }
  /// The fields of other cells' particles this module's tasks of `phase` read (besides their
  /// cells' bounds): what several ranks send of the proxies before that phase. A field written
  /// by an earlier phase of the step and read by this one must be listed (the MPI tests compare
  /// runs on 1 and N ranks bit for bit, which finds an omission); at the end of a step every
  /// field of what changed is sent, less fields_written_from_forces' complement among the
  /// force phase's and fields_of_owners_only (above).
  virtual std::vector<particles::Field> fields_read_across_cells(CrossRead phase) const {
    (void)phase;
    return {};
  }
  /// The scene's parameters changed between steps (Engine::change_parameters: only keys that
  /// may change mid-run): re-read what this module keeps of them.
  virtual void on_parameters_changed(const scene::Scene& scene) { (void)scene; }
  /// Called after the space was rebuilt (cells renumbered, particles re-sorted).
  virtual void on_rebuild(const space::Space& space) { (void)space; }
  /// After on_rebuild, on every rank: values over all ranks a module keeps until the next
  /// rebuild (e.g. the largest particle mass).
  virtual void prepare_across_ranks(const RankReducer& reducer) { (void)reducer; }
  /// After the pre-force graph, before the force graph, on every rank: what the force tasks
  /// read summed over the ranks (e.g. the gravity mesh's density).
  virtual void combine_across_ranks(const RankReducer& reducer) { (void)reducer; }
};

}  // namespace banyan::engine
