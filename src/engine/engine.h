// The engine: owns the scene, the particles, the space of cells and the physics modules, and
// advances the system with kick-drift-kick leapfrog on hierarchical time bins. Each step is
// task graphs run on the thread pool: the drift of the leaf cells the step reads (its active
// leaves and their neighbours; every leaf where a module reads them all), then (after the
// tree is refreshed or rebuilt) the force, kick and time-step tasks of the active cells.
// Snapshots, statistics and checkpoints are written between steps.
#pragma once

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "base/error.h"
#include "domain/proxy.h"
#include "engine/physics_module.h"
#include "engine/scheduler.h"
#include "engine/statistics.h"
#include "io/atomic_file.h"
#include "io/checkpoint.h"
#include "io/snapshot.h"
#include "scene/scene.h"
#include "space/space.h"
#include "timestep/timeline.h"

namespace banyan::hydro {
class Sph;
}

namespace banyan::engine {

struct RunOptions {
  std::filesystem::path output_dir = "runs/out";
  int threads = 1;
  bool quiet = false;                  ///< no progress lines on stdout (run.log still gets them)
  std::string scene_file;              ///< for the "how to resume" line
  std::vector<std::string> overrides;  ///< this session's -P, for the "how to resume" line
  bool dump_graph = false;             ///< write the first step's task graph as Graphviz dot
};

/// Why run() returned.
enum class StopReason { finished, max_run_hours, stop_file };

/// Timers of the last step, for the progress line and the benchmarks.
struct StepTimers {
  std::size_t tasks = 0;
  double busy_fraction = 0;
  double rebuild_seconds = 0;
  double step_seconds = 0;
  bool rebuilt = false;
};

/// True for a key that a restart may change (the output cadence and names, diagnostics,
/// checkpointing, a later TimeIntegration:time_end, when to repartition: it changes which rank
/// computes, not what); every other key stays the checkpoint's,
/// as changing it would make the resumed run differ from the one that was checkpointed.
bool restart_may_change(std::string_view section, std::string_view key);
/// True for a physics key that may change between steps because it only steers what comes next
/// (Engine::change_parameters): the Courant factor (the next time-steps) and the gravity
/// tree's opening (the next walks).
bool mid_run_may_change(std::string_view section, std::string_view key);

/// Names of every task type a run of `scene` creates (the engine's, then its modules'), found
/// without running it or allocating particles: for `banyan check`'s scene summary.
std::vector<std::string> task_type_names(const scene::Scene& scene);

/// The NaN detector's error inside a task (Engine::check_task): what is non-finite, for the
/// engine to complete with the task, the step and the dump (Engine::run_tasks).
class NonFiniteValue : public NumericalError {
 public:
  using NumericalError::NumericalError;
};

class Engine {
 public:
  /// A fresh run from initial conditions.
  Engine(scene::Scene scene, particles::Particles particles, RunOptions options);
  /// A run resumed from a checkpoint (its parameters, state and particles). `requested`: the
  /// parameters of the restart (its scene file and -P); each key they give that differs from
  /// the checkpoint's takes effect where restart_may_change() allows it and is refused
  /// otherwise (InputError naming the key and both values). A later TimeIntegration:time_end
  /// appends a segment to the time-line (see begin_segment()); an earlier one is refused.
  static Engine from_checkpoint(io::Checkpoint checkpoint, RunOptions options,
                                const scene::Parameters& requested);
  /// The same with the checkpoint's parameters changed by `overrides` (Section:key:value) only.
  static Engine from_checkpoint(io::Checkpoint checkpoint, RunOptions options,
                                const std::vector<std::string>& overrides = {});
  ~Engine();
  // Modules and tasks hold references into the engine: it never moves.
  Engine(const Engine&) = delete;
  Engine(Engine&&) = delete;

  /// Advances to TimeIntegration:time_end, or until a stop condition. Exceptions:
  /// NumericalError for NaN/Inf or dt < dt_min.
  StopReason run();

  // One step at a time (the Python module drives the engine so); run() is begin(), advance()
  // until finished() with the stop conditions between steps, then finish().
  /// The first forces, snapshot_0000, the first statistics row and the opening kick (a fresh
  /// run), or the restored cells (a resumed one). Once; later calls do nothing.
  void begin();
  /// True once begin() ran.
  bool begun() const { return begun_; }
  /// The particles before begin() (the initial conditions, which a caller may still change);
  /// std::logic_error after it.
  particles::Particles& initial_particles() {
    if (begun_) throw std::logic_error("Engine::initial_particles after the run began");
    return particles_;
  }
  /// One step (begin() first when it has not run); false once the run is finished().
  bool advance();
  /// True when the run has reached TimeIntegration:time_end (the end of its last segment).
  bool finished() const;
  /// True when every particle ends its step now (statistics rows and steering are taken here).
  bool synchronised() const { return last_updated_ == total_particles_now_; }
  /// The conserved quantities now (the particles predicted to this time), as a statistics row.
  GlobalStatistics statistics_now() const { return statistics_at(state_.ti_current); }
  /// A snapshot of the particles at this time into `file` (every leaf drifted here first); the
  /// run's own snapshot numbering and cadence are not touched.
  void write_snapshot_file(const std::filesystem::path& file);
  /// A checkpoint now, into the run's checkpoint folder (Restarts:subdir of the output folder),
  /// when Restarts:enable.
  void checkpoint() { write_checkpoint(); }
  /// A checkpoint now into `dir`, whatever Restarts:enable says (asked for explicitly).
  void checkpoint_to(const std::filesystem::path& dir) {
    begin();
    write_checkpoint_to(dir);
  }
  /// Changes particles at a step end where every particle ends its step (synchronised(), not
  /// the end of the time-line; one process): the particles are taken back to time() (their
  /// opening kick undone: v and u at t), `change` sets what it sets, and the step begins again
  /// from them as a run begins: forces and time-steps of every particle, the opening kick.
  /// std::logic_error when not at such a step end.
  void change_particles(const std::function<void(particles::Particles&)>& change);
  /// A field of `species` at time() (velocities and internal energies predicted from their
  /// mid-step values, positions drifted), as a copy: components one after the other.
  std::vector<double> values_at_time(int species, particles::Field field) const;
  /// Changes parameters between steps (`Section:key:value`, as -P): those a restart may change
  /// (restart_may_change) and those that only steer what comes next (mid_run_may_change); the
  /// modules re-read theirs, the output cadence restarts from now. InputError naming the key
  /// for any other, for a value the parameter table or the scene refuses, and for a
  /// TimeIntegration:time_end before the end of the current time-line; nothing changes then.
  void change_parameters(const std::vector<std::string>& overrides);
  /// What run() does after its last step: the last checkpoint and run.log's closing lines.
  void finish();
  /// Returns once the run's snapshots are in place: their flush to disk and rename run beside
  /// the steps (io::BackgroundCommit). run() and checkpoints wait for them themselves; a caller
  /// of advance() that opens a snapshot calls this first. Collective on several ranks; a failed
  /// commit throws on every rank.
  void wait_for_outputs();
  /// The output folder.
  const std::filesystem::path& output_dir() const { return options_.output_dir; }

  const particles::Particles& particles() const { return particles_; }
  const scene::Scene& scene() const { return scene_; }
  const space::Space& space() const { return space_; }
  long long step() const { return state_.step; }
  double time() const { return timeline_.time_of(state_.ti_current); }
  const StepTimers& last_step_timers() const { return timers_; }
  /// Particle drifts so far (a particle drifted in n steps counts n): what drift on demand saves.
  long long particles_drifted() const { return particles_drifted_; }
  /// Names of every task type this scene creates.
  std::vector<std::string> task_type_names() const;
  /// Text run() writes at the top of run.log, before its own header (the scene summary).
  void set_log_preamble(std::string text) { log_preamble_ = std::move(text); }

 private:
  Engine(scene::Scene scene, particles::Particles particles, RunOptions options, bool resumed,
         io::RunState state, std::vector<std::byte> space_state = {},
         std::vector<std::string> restart_changes = {});

  void register_task_types();
  // Several MPI ranks (engine_domain.cpp): each rank owns the top cells METIS gives it and
  // holds proxies of the foreign ones its pair tasks read; one rank: no-ops.
  /// Rebuilds the space at tick ti (every leaf drifted there). Several ranks: the proxies are
  /// dropped, the grid is computed from every rank's particles, the top cells are partitioned
  /// again when the grid changed, and one exchange moves each rank's particles to their owners
  /// and copies them to the ranks that hold their cells as proxies.
  void rebuild_space(timestep::IntegerTime ti);
  /// What a sync of the proxies sends: the fields the next phase reads (the leaves stay marked
  /// changed), or every field of the changed leaves, or every field of every leaf.
  /// `kicked`: as `changed`, at the end of a step whose opening kicks were given after the
  /// wake-up's sync (which brought the active particles' new bins): of an active particle the
  /// velocities, step begin and end and the modules' fields_of_kick do not travel, the holder
  /// replays the two kicks (the same arithmetic on the same values: its copy's velocities, u
  /// and old step, the received accelerations and rates, the new bin).
  enum class Sync { for_forces, states, for_wake_up, changed, kicked, everything };
  /// Brings the proxies up to their owners' particles and cell state (domain::sync_proxies):
  /// the leaves marked changed and the active ones.
  void sync_proxies(Sync what);
  /// Posts `fields` of the changed and active leaves to the linked ranks without waiting; the
  /// next graph receives them (add_proxy_receives).
  void post_proxy_fields(const std::vector<particles::Field>& fields);
  /// rows_changed_ for the particles of this rank's changed leaves: 1 for each particle that
  /// changed beyond a drift (in a leaf with changed_cell_'s kChanged): at the step's end (its
  /// every field is sent), or mid-step (the active ones: their fields the next phase reads).
  void mark_rows_changed(bool step_end);
  /// A RowSelection whose marks are mark_rows_changed's (settled fields and drifts unset).
  domain::RowSelection changed_rows(bool step_end);
  /// Per cell index, 1 where changed_cell_ has kChanged (the leaf changed beyond a drift).
  std::vector<std::uint8_t> changed_beyond_drift() const;
  /// The modules' per-top-cell data to the ranks that read it (PhysicsModule::top_cell_data).
  void exchange_top_cells();
  /// Adds to graph_ the recv_proxies task of each linked rank (fields posted by
  /// post_proxy_fields) and returns, per cell index, that of each proxy leaf (-1 elsewhere;
  /// empty when the fields do not travel asynchronously).
  std::vector<TaskId> add_proxy_receives();
  /// Owners of the top cells of `grid` from a METIS partition of the global particles' expected
  /// work (each weighted by how often its time bin is active), or with `measured` of the task
  /// time measured per top cell since the last partition. `counts`: particles per top cell, gas
  /// then collisionless (2 x cells; then the weights are the counts; empty: from this rank's
  /// own particles, the rows `own`, or every row it holds when null, summed over the ranks).
  void partition_top_cells(const space::TopGeometry& grid, bool measured = false,
                           std::vector<std::int64_t> counts = {}, const particles::RowRanges* own = nullptr);
  /// After a step on several ranks: its task time per rank; sets repartition_pending_ when
  /// Scheduler:repartition_threshold says so (domain::decide_repartition).
  void consider_repartition(double updated_fraction);
  /// True on every rank when `value` is true on some rank.
  bool any_rank(bool value) const;
  double max_over_ranks(double value) const;
  long long sum_over_ranks(long long value) const;
  /// The particles of this rank's top cells (no proxies) of `p` (particles_ or a copy in its
  /// order), in cell order.
  particles::Particles local_particles(const particles::Particles& p) const;
  /// Where local_particles(...) goes in a snapshot written by every rank (io::layout_by_top_cell).
  io::SnapshotLayout snapshot_layout() const;
  /// Particles over all ranks.
  long long total_particles() const;
  /// f(store, first, last) for each species' range of particles of each local top cell (all of
  /// the stores on one rank).
  template <class F>
  void for_each_local_range(F&& f) {
    for (auto& store : particles_.species) {
      if (store.empty()) continue;
      if (comm_ == MPI_COMM_NULL) {
        f(store, std::size_t(0), store.size());
        continue;
      }
      const int s = static_cast<int>(store.species());
      for (auto t : space_.top_cells())
        if (space_.is_local(t)) {
          const auto& c = space_.cells()[t];
          f(store, c.first[s], c.first[s] + c.count[s]);
        }
    }
  }
  /// Global time-steps on several ranks: the smallest of the ranks' global_bin_ for every
  /// particle (after the graph whose global_timestep task found this rank's).
  void agree_global_bin();
  /// Several ranks: this rank's part of the checkpoint in `dir` (io::checkpoint_part_name): its
  /// particles and the tree of each of its top cells; rank 0 then removes any other checkpoint.
  void write_checkpoint_parts(const std::filesystem::path& dir);
  /// On resuming: the space of the checkpoint from restored_space_ (the trees of the parts this
  /// rank read, or a one-rank tree), each top cell sent to its new owner and to the ranks
  /// holding it as a proxy: the cells of the checkpointed run, on any number of ranks.
  void restore_space();
  /// Per cell its top cell, and no top cell changed (after a rebuild or restore).
  void index_top_cells();
  /// Several ranks: each rank's time in tasks (summed over its threads), in proxy exchanges
  /// (waiting for the linked ranks included) and in the rebuilds' migrations, into run.log.
  void log_rank_times();
  /// Offload:mode / device / min_batch: where the interaction loops run (offload::configure),
  /// before the modules are made (they read the placement); exit 2 for `on` without a device.
  void configure_offload();
  void start();
  void one_step();
  /// Fraction of [time_begin, time_end] done (progress line, ETA).
  double run_fraction() const;
  /// Starts the next segment of the time-line, [end of this one, TimeIntegration:time_end],
  /// when a restart moved time_end later. Every particle ended its step at the end of this
  /// segment (closing kick, positions drifted, forces of that time), so it starts as a run
  /// does after its first forces: ticks from 0 on the new time base, time bins from the
  /// time-step criteria, opening kick. The ticks of earlier segments are not touched: a run
  /// resumed inside one is bitwise the run that was checkpointed.
  void begin_segment();
  /// The largest search radius: the kernel support of the largest h (of the gas `rows` when
  /// given: a rank's own particles among its proxies).
  double interaction_radius(const particles::RowRanges* rows = nullptr) const;
  void refresh_space(timestep::IntegerTime ti);
  void run_force_graph(timestep::IntegerTime ti, bool first);
  /// Finds the leaves with particles whose step ends at ti (active_leaves_, cell_active_).
  void find_active(timestep::IntegerTime ti);
  /// Drifts to ti the leaves this step reads: the active ones and those within the modules'
  /// neighbour search radius of them (every leaf if a module reads them all).
  void drift_for_step(timestep::IntegerTime ti);
  /// Drifts every leaf to ti (before a rebuild or a snapshot).
  void drift_all(timestep::IntegerTime ti);
  /// Drifts the listed leaves that are not at ti yet, as tasks; then the cells' bounds at ti.
  void drift_leaves(timestep::IntegerTime ti, const std::vector<space::CellIndex>& leaves);
  void drift_cell(space::CellIndex leaf);
  void init_cell(const space::Cell& cell);
  /// The closing or opening kick of the cell's particles whose step ends now; `replay`: as a
  /// holder replays an active proxy's kicks (sync_proxies), the engine's part (velocities, step
  /// begin and end) and the modules' whose kicked fields do not travel (replays_kick_).
  void kick_cell(const space::Cell& cell, bool opening, bool replay = false);
  void timestep_cell(const space::Cell& cell);
  timestep::IntegerTime next_step_end() const;
  /// Writes the records of the graph just run (graph_) as tasks_STEP_PHASE.csv and its edges
  /// as edges_STEP_PHASE.csv (a rank suffix with several ranks).
  void write_task_dump(long long step, const std::string& phase, std::span<const TaskRecord> records);
  /// Whether step `step` dumps its tasks (Scheduler:dump_tasks).
  bool dumps_step(long long step) const { return dump_tasks_every_ > 0 && step % dump_tasks_every_ == 0; }
  /// "_rankR" on several ranks (each writes its own graphs, task records and dumps), else "".
  std::string file_rank_suffix() const { return comm_ == MPI_COMM_NULL ? "" : "_rank" + std::to_string(rank_); }
  /// Outputs due at tick ti: the snapshot when one falls there; the statistics row when one is
  /// due and every particle is `synchronised` at ti (ends its step there); both at the end.
  void write_outputs_at(timestep::IntegerTime ti, bool is_end, bool synchronised);
  void write_snapshot(timestep::IntegerTime ti);
  /// The snapshot of the particles predicted to ti (as they are: `as_is`, before the first
  /// opening kick), into `file`.
  /// `in_background`: the flush to disk and rename go to commits_.
  void write_snapshot_to(timestep::IntegerTime ti, const std::filesystem::path& file, bool as_is,
                         bool in_background = false);
  void write_statistics(timestep::IntegerTime ti);
  void write_checkpoint();
  void write_checkpoint_to(const std::filesystem::path& dir);
  /// Every particle's step begins and ends at tick ti, no neighbour's bin recorded (a run's
  /// start, a new segment, particles changed between steps).
  void end_every_step_at(timestep::IntegerTime ti);
  void log(const std::string& line, bool to_stdout = true);
  GlobalStatistics statistics_at(timestep::IntegerTime ti) const;
  /// Predicts p (copies of some of particles_' fields, or particles_ itself) to tick ti.
  void predict(timestep::IntegerTime ti, particles::Particles& p) const;
  /// Predicts p.species[s], a copy of some fields of particles_' particles [first, first + n)
  /// of species s, to tick ti.
  void predict_range(timestep::IntegerTime ti, particles::Particles& p, int s, std::size_t first) const;
  /// Runs graph_ (phase: "drift", "pre-force", "force", "opening kick" for messages). With
  /// Scheduler:check_finite, the cells of each task are checked right after it ran, and every
  /// value before the session's first graph and after a graph with a task that check does not
  /// cover (the first non-finite value stops the run: fail_non_finite). `own_cells`: every task
  /// of the graph is the only one writing its cells (the engine's drift and kick).
  void run_tasks(const char* phase, bool record, bool own_cells);
  /// The check run_tasks runs after task `id`: throws when a cell of the task holds a
  /// non-finite floating-point value.
  void check_task(TaskId id, const Task& task) const;
  /// With Scheduler:check_finite: stops the run at the first non-finite value of any particle
  /// (`where`: when it was looked for, e.g. "after the force tasks").
  void check_finite(const std::string& where);
  /// Writes the dump snapshot, then throws NumericalError with `what` (value, field, particle),
  /// the step, the time, `where` and the dump's path.
  [[noreturn]] void fail_non_finite(const std::string& what, const std::string& where);
  /// What a snapshot at time `t` records beside the particles.
  io::SnapshotInfo snapshot_info(double t) const;
  double session_seconds() const;

  /// One floating-point component of a field of one species (the NaN detector's columns).
  struct FloatColumn {
    int species = 0;
    particles::Field field{};
    int component = 0;
    const double* data = nullptr;
  };

  scene::Scene scene_;
  /// This rank's particles (all of them on one rank), then after each rebuild in the same
  /// stores, sorted by cell with them, the proxies of the foreign top cells its tasks read.
  particles::Particles particles_;
  /// Several ranks: MPI_COMM_WORLD; one: MPI_COMM_NULL.
  MPI_Comm comm_ = MPI_COMM_NULL;
  /// The modules' RankReducer: MPI_Allreduce over comm_ (nothing while it is MPI_COMM_NULL).
  struct Reducer final : RankReducer {
    const MPI_Comm* comm;
    explicit Reducer(const MPI_Comm* c) : comm(c) {}
    void sum(std::span<std::int64_t> values) const override;
    void max(std::span<double> values) const override;
  } reducer_{&comm_};
  int rank_ = 0, ranks_ = 1;
  /// Owners of the top cells of owner_grid_ (several ranks), and what is exchanged with whom.
  std::vector<std::int32_t> owner_;
  space::TopGeometry owner_grid_;
  domain::ProxyPlan proxies_;
  /// Several ranks without a module reading every cell: the force loop's fields of the proxies
  /// travel while the force graph runs (recv_proxies tasks), after their cells' states.
  bool async_fields_ = false;
  domain::ProxyFieldsInFlight fields_in_flight_;
  TaskTypeId recv_type_ = 0;
  /// A module reads every particle (PhysicsModule::replicates_particles): every top cell is a proxy.
  bool proxies_everywhere_ = false;
  /// Per cell: 1 for a leaf whose particles or state changed since the last sync_proxies (a
  /// drift, the tasks of an active leaf, a wake-up): only those are sent. Per cell: its top cell.
  std::vector<std::uint8_t> changed_cell_;
  /// Several ranks, per cell: the tick this rank's copy of the leaf's particles is drifted to
  /// (a proxy's may lag its cell's ti_drift, its owner's, which a mid-step sync of states sets
  /// before the particles follow). Kept by drift_cell and the step end's sync.
  std::vector<timestep::IntegerTime> rows_drift_;
  /// rows_drift_ from every leaf's drift tick (where every copy is its owner's particles).
  void reset_rows_drift();
  /// Per species, per row: mark_rows_changed's marks (read for the rows of the sent leaves only).
  std::array<std::vector<std::uint8_t>, particles::kSpeciesCount> rows_changed_;
  /// The fields the modules read across cells in the force graph and after it.
  std::vector<particles::Field> force_fields_, wake_up_fields_;
  /// What the mid-step syncs send of those: of force_fields_, the modules'
  /// fields_written_before_forces; of wake_up_fields_, what the force graph writes (below).
  /// Every other field of an active particle a proxy has from the step's start, drifted by the
  /// rank that holds it as by its owner.
  std::vector<particles::Field> force_sync_fields_, wake_up_sync_fields_;
  /// Of force_fields_, those nothing writes of an active particle from the force graph on (the
  /// engine: accelerations, potentials, velocities, step ends and bins; the modules:
  /// fields_written_from_forces), and the modules' fields_of_init (which the holders' init tasks
  /// make): the step end's sync leaves them out for the active particles.
  std::vector<particles::Field> settled_fields_;
  /// Those and what a holder makes itself after Sync::kicked's: the velocities and step begin
  /// and end (its replay of the kicks), the bins where the wake-up's sync sent them.
  std::vector<particles::Field> kicked_settled_fields_;
  /// Per module: its kick is replayed on the active proxies (PhysicsModule::fields_of_kick).
  std::vector<std::uint8_t> replays_kick_;
  /// The fields the step end's sync sends: every field the stores hold but the IDs (which never
  /// change once a proxy holds its particle) and the modules' fields_of_owners_only.
  std::vector<particles::Field> step_end_fields_;
  /// Scheduler:repartition_threshold, a repartition decided for the next rebuild (which comes
  /// when the cells need it, as without repartitions: results do not change), and this
  /// rank's task time per top cell since the last partition (its weights).
  double repartition_threshold_ = 0;
  bool repartition_pending_ = false;
  std::vector<double> top_cost_;
  int repartitions_ = 0;
  std::vector<space::CellIndex> top_of_cell_;
  /// Bytes this rank sent in proxy syncs (run.log).
  double exchange_bytes_ = 0;
  /// Foreign top cells received whole by the modules' top-cell exchanges, over the run.
  double top_cells_received_ = 0;
  /// Foreign top cells whose summary arrived (received whole or not), over the run.
  double top_cells_summarised_ = 0;
  bool begun_ = false;
  long long total_particles_now_ = -1;  ///< particles over all ranks at the last step (synchronised())
  /// changed_cell_ bits: kDrifted, the leaf was drifted (its drift fields changed); kChanged,
  /// anything else of it may have (kicks, forces, bins, wake-ups).
  static constexpr std::uint8_t kDrifted = 1, kChanged = 2;
  /// Marks leaf `c` changed (tasks run concurrently: an atomic or).
  void mark_changed(space::CellIndex c, std::uint8_t how = kChanged) {
    if (comm_ != MPI_COMM_NULL)
      std::atomic_ref<std::uint8_t>(changed_cell_[std::size_t(c)]).fetch_or(how, std::memory_order_relaxed);
  }
  RunOptions options_;
  space::Space space_;
  std::vector<std::unique_ptr<PhysicsModule>> modules_;
  TaskRegistry registry_;
  TaskGraph graph_;
  std::unique_ptr<Scheduler> scheduler_;
  /// The flush and rename of the run's snapshots (rank 0's, on several ranks).
  io::BackgroundCommit commits_;
  TaskTypeId drift_type_ = 0, init_type_ = 0, kick2_type_ = 0, timestep_type_ = 0, kick1_type_ = 0,
             global_dt_type_ = 0;
  timestep::TimeLine timeline_;
  io::RunState state_;
  bool resumed_ = false;
  bool deterministic_ = false;
  int max_bin_ = timestep::kMaxTimeBins;
  int dump_tasks_every_ = 0;
  long long dump_step_ = -1;         ///< the step being dumped (-1: none)
  int drift_dumps_ = 0;              ///< drift graphs dumped in it so far
  std::vector<PassRecord> pass_log_;  ///< its passes outside the graphs (Scheduler::for_each)
  std::int64_t dump_write_ns_ = 0;    ///< the time it spent writing its dumps so far
  bool check_finite_ = false;  ///< Scheduler:check_finite
  std::string offload_line_;   ///< run.log: where the interaction loops run
  /// The NaN detector's columns and rule for the graph being run (see run_tasks).
  std::vector<FloatColumn> float_columns_;
  bool tasks_own_cells_ = false;
  /// A task of the graph being run was not checked (no cell, or not ordered against the other
  /// writers of its cells): the graph's values are checked after it.
  mutable std::atomic<bool> unchecked_tasks_{false};
  bool all_finite_ = false;  ///< every value was finite when the last graph ended
  /// Current step: tick of the forces, drift interval, kick phase.
  timestep::IntegerTime ti_force_ = 0;
  bool kick_opening_only_ = false;
  int global_bin_ = 0;  ///< global time-stepping: the bin every particle takes
  /// This step's active leaves and, per cell index, 1 for a cell holding active particles.
  std::vector<space::CellIndex> active_leaves_;
  /// The active proxy leaves (foreign, holding particles whose step ends now), and those with
  /// this rank's active leaves, each in the order of the space's leaves: what the step's
  /// passes go over instead of every leaf.
  std::vector<space::CellIndex> active_proxies_, active_with_proxies_;
  std::vector<std::uint8_t> cell_active_;
  /// The leaf pairs of the last drift_for_step (StepTasks::candidate_pairs); cleared when the
  /// cells are renumbered.
  std::vector<space::CellPair> step_pairs_;
  /// Per cell index: set by tasks that changed particles of a leaf that is not active.
  std::vector<std::uint8_t> cell_changed_;
  /// Drift on demand, from the modules: every leaf each step, or a search factor (0: none).
  bool drift_every_leaf_ = false;
  double neighbour_search_factor_ = 0;
  double h_growth_bound_ = 1;
  long long particles_drifted_ = 0;
  std::ofstream run_log_;
  std::string log_preamble_;
  std::chrono::steady_clock::time_point wall_start_;
  double wall_at_start_ = 0;  ///< wall seconds of earlier sessions (restarts)
  double last_checkpoint_wall_ = 0;
  double last_progress_wall_ = -1e300;
  double session_start_fraction_ = 0;
  long long last_updated_ = 0;
  double last_dt_ = 0;
  /// Keys the restart changed ("Section:key: old -> new"), logged by start().
  std::vector<std::string> restart_changes_;
  StepTimers timers_;
  std::vector<std::byte> restored_space_;  ///< the checkpoint's tree, used once by start()
  std::int64_t busy_ns_ = 0, wall_ns_ = 0;
  /// Session totals: task time (all threads, the force and density graphs), time in
  /// sync_proxies and in rebuild_space's exchanges (several ranks).
  double task_seconds_ = 0, exchange_seconds_ = 0, migration_seconds_ = 0, exchange_wait_seconds_ = 0;
  timestep::IntegerTime drift_target_ = 0;
  /// Measured cost of each (type, ci, cj) task last time it ran: the weights of this step's.
  std::unordered_map<std::uint64_t, double> last_cost_;
};

}  // namespace banyan::engine
