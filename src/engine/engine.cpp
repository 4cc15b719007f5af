#include "engine/engine.h"
#include "offload/kernels.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>

#include "base/error.h"
#include "base/mpi.h"
#include "domain/exchange.h"
#include "gravity/external_potential.h"
#include "gravity/self_gravity.h"
#include "hydro/sph.h"
#include "io/atomic_file.h"
#include "io/snapshot.h"
#include "simd/kernels.h"

namespace banyan::engine {

using particles::Field;
using timestep::IntegerTime;
using timestep::next_output_tick;

namespace {

std::string format_duration(double s) {
  if (!std::isfinite(s) || s < 0) return "--:--:--";
  long long t = static_cast<long long>(s + 0.5);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%02lld:%02lld:%02lld", t / 3600, (t / 60) % 60, t % 60);
  return buf;
}

std::uint64_t task_key(const Task& t) {
  return (std::uint64_t(t.type) << 48) ^ (std::uint64_t(std::uint32_t(t.ci)) << 24) ^
         std::uint64_t(std::uint32_t(t.cj));
}

/// The physics modules `scene` switches on, in the order their tasks are added: SPH, external
/// potential, self-gravity (which adds the external field to its potential energy).
std::vector<std::unique_ptr<PhysicsModule>> make_modules(const scene::Scene& scene,
                                                         particles::Particles& particles,
                                                         const timestep::TimeLine& timeline) {
  std::vector<std::unique_ptr<PhysicsModule>> modules;
  if (scene.modules.hydro) modules.push_back(std::make_unique<hydro::Sph>(scene, particles, timeline));
  const gravity::ExternalPotential* external = nullptr;
  if (scene.modules.external_potential) {
    auto ext = std::make_unique<gravity::ExternalPotential>(scene, particles);
    external = ext.get();
    modules.push_back(std::move(ext));
  }
  if (scene.modules.self_gravity)
    modules.push_back(std::make_unique<gravity::SelfGravity>(scene, particles, timeline, external));
  return modules;
}

/// The engine's task types, then each module's, as a run of `scene` with `modules` creates them.
std::vector<std::string> task_types_of(const scene::Scene& scene,
                                       const std::vector<std::unique_ptr<PhysicsModule>>& modules) {
  std::vector<std::string> out = {"drift", "init_forces", "kick2", "timestep", "kick1"};
  if (mpi::size() > 1) out.push_back("recv_proxies");
  if (scene.time.global_timestep) out.push_back("global_timestep");
  for (const auto& m : modules)
    for (auto& n : m->task_type_names()) out.push_back(n);
  return out;
}

}  // namespace

std::vector<std::string> task_type_names(const scene::Scene& scene) {
  // The modules only read their settings here: an empty particle set and a time-line suffice.
  auto particles = particles::Particles::for_modules(scene.modules);
  timestep::TimeLine timeline;
  timeline.time_begin = scene.time.time_begin;
  timeline.time_end = scene.time.time_end;
  return task_types_of(scene, make_modules(scene, particles, timeline));
}

Engine::Engine(scene::Scene scene, particles::Particles particles, RunOptions options)
    : Engine(std::move(scene), std::move(particles), std::move(options), false, io::RunState{}) {}

Engine::Engine(scene::Scene scene, particles::Particles particles, RunOptions options, bool resumed,
               io::RunState state, std::vector<std::byte> space_state,
               std::vector<std::string> restart_changes)
    : scene_(std::move(scene)),
      particles_(std::move(particles)),
      options_(std::move(options)),
      space_(space::SpaceSettings{}),
      graph_(registry_),
      state_(state),
      resumed_(resumed),
      restart_changes_(std::move(restart_changes)),
      restored_space_(std::move(space_state)) {
  if (!(state_.segment_end > state_.segment_begin)) {  // a fresh run: its first segment
    state_.segment_begin = scene_.time.time_begin;
    state_.segment_end = scene_.time.time_end;
  }
  timeline_.time_begin = state_.segment_begin;
  timeline_.time_end = state_.segment_end;
  max_bin_ = timeline_.bin_for_dt(scene_.time.dt_max);
  deterministic_ = scene_.params.get_bool("Scheduler", "deterministic");
  if (mpi::size() > 1) {
    comm_ = MPI_COMM_WORLD;
    rank_ = mpi::rank();
    ranks_ = mpi::size();
    // What several ranks do not do yet stops here, on every rank alike (the scene is the same).
  }
  drift_every_leaf_ = scene_.params.get_bool("Scheduler", "drift_all");
  dump_tasks_every_ = static_cast<int>(scene_.params.get_int("Scheduler", "dump_tasks"));
  check_finite_ = scene_.params.get_bool("Scheduler", "check_finite");
  // (Read on one rank too: the setting of the scene; it acts on several ranks only.)
  repartition_threshold_ = scene_.params.get_real("Scheduler", "repartition_threshold");
  try {
    simd::select_target(scene_.params.get_string("Scheduler", "simd"));
  } catch (const std::invalid_argument& e) {
    throw InputError(std::string("Scheduler:simd: ") + e.what());
  }
  configure_offload();
  modules_ = make_modules(scene_, particles_, timeline_);

  space::SpaceSettings settings;
  settings.dimension = scene_.dimension;
  settings.periodic = scene_.boundary == scene::Boundary::periodic;
  settings.box = scene_.box_size;
  settings.cell_split_size = scene_.cell_split_size;
  for (const auto& m : modules_) {
    settings.kernel_support_factor = std::max(settings.kernel_support_factor, m->kernel_support_factor());
    drift_every_leaf_ = drift_every_leaf_ || m->reads_every_cell();
    proxies_everywhere_ = proxies_everywhere_ || m->replicates_particles();
    for (auto [phase, list] : {std::pair{CrossRead::forces, &force_fields_}, std::pair{CrossRead::wake_up, &wake_up_fields_}})
      for (auto f : m->fields_read_across_cells(phase))
        if (std::find(list->begin(), list->end(), f) == list->end()) list->push_back(f);
    neighbour_search_factor_ = std::max(neighbour_search_factor_, m->neighbour_search_factor());
    h_growth_bound_ = std::max(h_growth_bound_, m->smoothing_length_growth_bound());
  }
  {
    using particles::Field;
    auto has = [](const std::vector<Field>& list, Field f) { return std::find(list.begin(), list.end(), f) != list.end(); };
    auto add = [&](std::vector<Field>& list, Field f) {
      if (!has(list, f)) list.push_back(f);
    };
    // What the force graph and what follows it write of an active particle: the engine's kicks
    // and time-steps, and each module's fields_written_from_forces; what the pre-force tasks
    // write on the owner alone; what no task reads of a proxy (and the IDs, which a proxy has
    // from the rebuild that made it).
    std::vector<Field> written = {Field::acceleration, Field::potential, Field::velocities,
                                  Field::ti_begin,     Field::ti_end,    Field::time_bin};
    std::vector<Field> before, owners_only = {Field::particle_ids}, of_init;
    for (const auto& m : modules_) {
      for (auto f : m->fields_of_init()) of_init.push_back(f);
      for (auto f : m->fields_written_from_forces()) written.push_back(f);
      for (auto f : m->fields_written_before_forces()) before.push_back(f);
      for (auto f : m->fields_of_owners_only()) owners_only.push_back(f);
    }
    for (auto f : force_fields_) {
      if (!has(written, f)) settled_fields_.push_back(f);
      if (has(before, f)) force_sync_fields_.push_back(f);
    }
    // What the holders' init tasks make of their active proxies (read by the force loop, or not).
    for (auto f : of_init) add(settled_fields_, f);
    for (auto f : wake_up_fields_)
      if (has(written, f)) wake_up_sync_fields_.push_back(f);
    kicked_settled_fields_ = settled_fields_;
    for (auto f : {Field::velocities, Field::ti_begin, Field::ti_end}) add(kicked_settled_fields_, f);
    for (const auto& m : modules_) {
      const auto kicked = m->fields_of_kick();
      replays_kick_.push_back(!kicked.empty());
      for (auto f : kicked) add(kicked_settled_fields_, f);
    }
    if (has(wake_up_sync_fields_, Field::time_bin)) add(kicked_settled_fields_, Field::time_bin);
    // The stores' fields are those of the run (the modules made theirs above).
    for (const auto& store : particles_.species)
      for (auto f : store.fields())
        if (!has(owners_only, f)) add(step_end_fields_, f);
  }
  space_ = space::Space(settings);
  async_fields_ = comm_ != MPI_COMM_NULL && !proxies_everywhere_;
  register_task_types();
  scheduler_ = std::make_unique<Scheduler>(options_.threads);
  space_.set_parallel(scheduler_->parallel_for());  // the rebuild and the leaves' measures

  wall_at_start_ = state_.wall_seconds;
  last_checkpoint_wall_ = state_.wall_seconds;
  if (rank_ != 0) return;  // the run's files are rank 0's (snapshots are written by every rank)
  std::filesystem::create_directories(options_.output_dir);
  io::write_text_atomic(options_.output_dir / "used_parameters.yml", scene_.params.to_yaml());
  run_log_.open(options_.output_dir / "run.log", resumed_ ? std::ios::app : std::ios::trunc);
  const auto stats = options_.output_dir / "statistics.csv";
  if (resumed_ && std::filesystem::exists(stats)) {
    // Rows written after the checkpoint belong to the interrupted session: drop them.
    std::filesystem::resize_file(stats, state_.statistics_bytes);
  } else {
    std::ofstream(stats, std::ios::trunc) << statistics_csv_header();
  }
}

Engine::~Engine() = default;

double Engine::session_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start_).count();
}

void Engine::log(const std::string& line, bool to_stdout) {
  if (rank_ != 0) return;
  run_log_ << line << '\n';
  run_log_.flush();
  if (to_stdout && !options_.quiet) std::cout << line << std::endl;
}

void Engine::register_task_types() {
  auto cell = [this](const Task& t) -> const space::Cell& { return space_.cells()[t.ci]; };
  drift_type_ = registry_.register_type("drift", [this](const Task& t, int) { drift_cell(t.ci); });
  init_type_ =
      registry_.register_type("init_forces", [this, cell](const Task& t, int) { init_cell(cell(t)); });
  kick2_type_ = registry_.register_type("kick2", [this, cell](const Task& t, int) {
    if (!kick_opening_only_) kick_cell(cell(t), false);
  });
  timestep_type_ =
      registry_.register_type("timestep", [this, cell](const Task& t, int) { timestep_cell(cell(t)); });
  kick1_type_ = registry_.register_type("kick1", [this, cell](const Task& t, int) {
    kick_cell(cell(t), true);
    space_.measure_leaf(particles_, t.ci);  // new velocities and step ends
  });
  global_dt_type_ = registry_.register_type("global_timestep", [this](const Task&, int) {
    // Every particle is active with global time-steps: all take the smallest bin (of this
    // rank's particles; several ranks agree on the smallest after the graph: agree_global_bin).
    int b = timestep::kMaxTimeBins;
    for_each_local_range([&](particles::ParticleStore& store, std::size_t first, std::size_t last) {
      const auto* bin = store.data<std::int8_t>(Field::time_bin);
      for (std::size_t i = first; i < last; ++i) b = std::min<int>(b, bin[i]);
    });
    global_bin_ = b;
    for_each_local_range([&](particles::ParticleStore& store, std::size_t first, std::size_t last) {
      auto* bin = store.data<std::int8_t>(Field::time_bin);
      std::fill(bin + first, bin + last, static_cast<std::int8_t>(b));
    });
  });
  if (comm_ != MPI_COMM_NULL)
    recv_type_ = registry_.register_type(
        "recv_proxies", [](const Task&, int) {},
        [this](const Task& t, int) { return fields_in_flight_.try_receive(particles_, space_, std::size_t(t.payload)); });
  for (auto& m : modules_) m->register_task_types(registry_);
}

std::vector<std::string> Engine::task_type_names() const { return task_types_of(scene_, modules_); }

double Engine::interaction_radius(const particles::RowRanges* rows) const {
  const double factor = space_.settings().kernel_support_factor;
  const auto& gas = particles_.gas();
  if (factor == 0 || !gas.has(Field::smoothing_length)) return 0;
  const double* h = gas.data<double>(Field::smoothing_length);
  const auto work = particles::row_pieces(rows ? (*rows)[0] : std::vector<std::pair<std::size_t, std::size_t>>{{0, gas.size()}},
                                          16384);
  const double r = scheduler_->parallel_for().reduce(
      work.pieces.size(), work.grain, 0.0,
      [&](std::size_t first, std::size_t last) {
        double m = 0;
        for (std::size_t k = first; k < last; ++k)
          for (std::size_t i = work.pieces[k].first; i < work.pieces[k].second; ++i) m = std::max(m, h[i]);
        return m;
      },
      [](double a, double b) { return std::max(a, b); });
  return factor * r;
}

void Engine::refresh_space(IntegerTime ti) {
  const auto t0 = std::chrono::steady_clock::now();
  timers_.rebuilt = false;
  // The cells' bounds (measured where drifted, bounds elsewhere) decide; a rebuild drifts all.
  // Several ranks: each measures its own cells, the measures are combined (the one-rank answer).
  auto measure = space_.drift_measure();
  measure.h_max = max_over_ranks(measure.h_max);
  measure.top_drift = max_over_ranks(measure.top_drift);
  measure.leaf_strayed = any_rank(measure.leaf_strayed);
  // A repartition waits for the next rebuild (SWIFT forces one): the cells are rebuilt when and
  // as they would be without it, so that it changes who computes, not what is computed.
  if (space_.needs_rebuild(measure, space_.settings().kernel_support_factor)) {
    drift_all(ti);
    rebuild_space(ti);
    for (auto& m : modules_) m->on_rebuild(space_), m->prepare_across_ranks(reducer_);
    last_cost_.clear();  // cells are renumbered: last step's task costs no longer apply
    timers_.rebuilt = true;
    find_active(ti);
  }
  timers_.rebuild_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void Engine::find_active(IntegerTime ti) {
  const auto& cells = space_.cells();
  const auto& leaves = space_.leaves();
  cell_active_.assign(cells.size(), 0);
  // Blocks of leaves in parallel, each listing its active ones; joined in leaf order.
  const ParallelFor parallel = scheduler_->parallel_for();
  const auto split = parallel.split(leaves.size(), 256);
  std::vector<std::vector<space::CellIndex>> found(split.count);
  parallel(split.count, [&](std::size_t b, int) {
    for (std::size_t k = split.first(b); k < split.last(b, leaves.size()); ++k) {
      const auto leaf = leaves[k];
      if (cells[leaf].size() && cells[leaf].ti_end_min == ti) found[b].push_back(leaf);
    }
  });
  // Active proxies too (a local leaf beside one is read by its owner); tasks only for local ones.
  active_leaves_.clear(), active_proxies_.clear(), active_with_proxies_.clear();
  for (const auto& list : found)
    for (auto leaf : list) {
      (cells[leaf].foreign ? active_proxies_ : active_leaves_).push_back(leaf);
      active_with_proxies_.push_back(leaf);
      for (auto k = leaf; k != space::kNoCell && !cell_active_[k]; k = cells[k].parent) cell_active_[k] = 1;
    }
}

void Engine::drift_leaves(IntegerTime ti, const std::vector<space::CellIndex>& leaves) {
  drift_target_ = ti;
  graph_.clear();
  for (auto leaf : leaves) {
    auto& c = space_.cells()[leaf];
    // Drifted from where this rank's copy of the particles is (rows_drift_): a proxy's cell
    // tick is its owner's, which a mid-step sync of states sets whether or not this rank has
    // drifted its copy yet.
    if (!rows_drift_.empty() && rows_drift_[std::size_t(leaf)] != c.ti_drift) {
      c.ti_drift = rows_drift_[std::size_t(leaf)];
      if (c.ti_drift == ti) {  // the copy is drifted already: only its bounds to measure
        space_.measure_positions(particles_, leaf);
        mark_changed(leaf, kDrifted);
      }
    }
    if (c.ti_drift == ti) continue;
    if (c.size()) {
      graph_.add_task(drift_type_, leaf, -1, 0, double(c.size()));
      particles_drifted_ += static_cast<long long>(c.size());
    } else {
      c.ti_drift = ti;
      if (!rows_drift_.empty()) rows_drift_[std::size_t(leaf)] = ti;
      mark_changed(leaf, kDrifted);
    }
  }
  if (!graph_.empty()) {
    const bool dump = dump_step_ >= 0;
    run_tasks("drift", dump, true);
    timers_.tasks += graph_.size();
    if (dump) write_task_dump(dump_step_, "drift" + std::to_string(++drift_dumps_), scheduler_->records());
  }
  space_.bounds_at(ti, timeline_.time_base(), h_growth_bound_);
}

void Engine::drift_all(IntegerTime ti) { drift_leaves(ti, space_.leaves()); }

void Engine::drift_for_step(IntegerTime ti) {
  if (drift_every_leaf_) return step_pairs_.clear(), drift_all(ti);
  // The active leaves and every leaf within the search radius of one (on the bounds of the
  // leaves not drifted: they cover where those particles can be now, and the radius of a
  // smoothing length grown by one drift). The density loop's pairs are built on the same
  // bounds once these are drifted, so they are a subset; the force loop's too, as the
  // density loop grows no h beyond the search radius without building its pairs again. The
  // graphs' tasks select theirs from these (StepTasks::candidate_pairs, Space::pairs_among).
  const auto& cells = space_.cells();
  std::vector<std::uint8_t> mark(cells.size(), 0);
  std::vector<space::CellIndex> need;
  auto add = [&](space::CellIndex c) {
    if (!mark[c]) need.push_back(c);
    mark[c] = 1;
  };
  // Active proxies too: their owner drifts them, and drifted here alike their bounds are the
  // owner's measured ones, so that the pairs below (and the density loop's) are the one-rank pairs.
  for (auto leaf : active_with_proxies_) add(leaf);
  step_pairs_.clear();
  if (neighbour_search_factor_ > 0) {
    space_.bounds_at(ti, timeline_.time_base(), h_growth_bound_);
    const double f = neighbour_search_factor_;
    step_pairs_ = space_.leaf_pairs([f](const space::Cell& c) { return f * c.h_max; }, true, cell_active_);
    for (const auto& p : step_pairs_) {
      add(p.ci);
      add(p.cj);
    }
  }
  drift_leaves(ti, need);
}

void Engine::run_force_graph(IntegerTime ti, bool first) {
  ti_force_ = ti;
  kick_opening_only_ = first;
  const auto& cells = space_.cells();
  const auto& active_leaves = active_leaves_;
  const auto& cell_active = cell_active_;
  // Smoothing lengths of the active particles change in the density loop: their leaves are
  // measured again before the next pairs are built.
  // Several ranks: the proxies then take their owners' new values (engine_domain.cpp): their
  // cells' states now (the next pairs are built on them), the fields the force tasks read now
  // or, after the last pass, while the force graph runs.
  auto measure_active = [&](bool last) {
    space_.measure_positions(particles_, active_leaves);
    sync_proxies(async_fields_ ? Sync::states : Sync::for_forces);
    if (last && async_fields_) post_proxy_fields(force_sync_fields_);
    space_.bounds_at(ti, timeline_.time_base(), h_growth_bound_);
  };
  const bool dump = dumps_step(state_.step);
  const std::string rank_suffix = file_rank_suffix();
  auto run_graph = [&](const char* phase, const char* what) {
    if (options_.dump_graph && state_.step <= 1 && !first) {
      std::ostringstream dot;
      write_dot(dot, graph_);
      io::write_text_atomic(
          options_.output_dir / ("graph_" + std::to_string(state_.step) + "_" + phase + rank_suffix + ".dot"),
          dot.str());
    }
    for (std::size_t t = 0; t < graph_.size(); ++t) {
      auto it = last_cost_.find(task_key(graph_.task(TaskId(t))));
      if (it != last_cost_.end()) graph_.set_weight(TaskId(t), it->second);
    }
    run_tasks(what, true, false);
    timers_.tasks += graph_.size();
    busy_ns_ += scheduler_->stats().busy_ns;
    task_seconds_ += 1e-9 * double(scheduler_->stats().busy_ns);
    wall_ns_ += scheduler_->stats().wall_ns * scheduler_->threads();
    const auto records = scheduler_->records();
    for (std::size_t t = 0; t < records.size(); ++t)
      last_cost_[task_key(graph_.task(TaskId(t)))] = double(records[t].end_ns - records[t].start_ns);
    if (comm_ != MPI_COMM_NULL)  // each task's time to its local cells' top cells
      for (std::size_t t = 0; t < records.size(); ++t) {
        const Task& task = graph_.task(TaskId(t));
        const double cost = 1e-9 * double(records[t].end_ns - records[t].start_ns);
        const bool i_local = task.ci >= 0 && space_.is_local(task.ci);
        const bool j_local = task.cj >= 0 && space_.is_local(task.cj);
        const double share = i_local && j_local ? 0.5 : 1.0;
        if (i_local) top_cost_[std::size_t(top_of_cell_[std::size_t(task.ci)])] += share * cost;
        if (j_local) top_cost_[std::size_t(top_of_cell_[std::size_t(task.cj)])] += share * cost;
      }
    if (dump) write_task_dump(state_.step, phase, records);
  };
  const std::vector<TaskId> none(cells.size(), -1);

  // Phase 1: what must finish before any force (SPH density and smoothing lengths).
  for (int attempt = 0;; ++attempt) {
    graph_.clear();
    StepTasks pre{graph_, space_, ti,   active_leaves, cell_active, active_proxies_,
                  none,   none,   none, none,          scene_.time.global_timestep};
    std::vector<TaskId> settled(cells.size(), -1);
    pre.leaf_settled = settled;
    pre.candidate_pairs = step_pairs_;
    for (auto& m : modules_) m->add_pre_force_tasks(pre);
    // (Several ranks run it when empty too: every rank takes part in the same reductions and
    // exchanges, whether or not it has tasks this step.)
    if (graph_.empty() && comm_ == MPI_COMM_NULL) break;
    run_graph(attempt == 0 ? "density" : ("density_rerun" + std::to_string(attempt)).c_str(), "pre-force");
    bool again = false;
    for (auto& m : modules_) again = m->pre_force_needs_rerun() || again;
    if (!any_rank(again)) break;
    if (attempt >= 8)
      throw NumericalError("the density loop did not settle after " + std::to_string(attempt + 1) +
                           " attempts at step " + std::to_string(state_.step));
    measure_active(false);
    drift_for_step(ti);  // larger smoothing lengths may reach leaves not drifted yet
  }
  measure_active(true);  // the force pairs are built on the new smoothing lengths
  exchange_top_cells();   // e.g. the gravity tree's multipoles and the foreign cells its walks open
  for (auto& m : modules_) m->combine_across_ranks(reducer_);  // e.g. the gravity mesh

  // Phase 2: forces, closing kick, new time-steps.
  graph_.clear();
  std::vector<TaskId> begin(cells.size(), -1), end(cells.size(), -1), tstep(cells.size(), -1);
  const bool more_steps = ti < timestep::kMaxTicks;
  // The opening kick (phase 3) follows, except at the end and after the first forces (the
  // first opening kick follows snapshot_0000, see start()).
  const bool opening = more_steps && !first;
  for (auto leaf : active_leaves) {
    const double w = double(cells[leaf].size());
    begin[leaf] = graph_.add_task(init_type_, leaf, -1, 0, w);
    end[leaf] = graph_.add_task(kick2_type_, leaf, -1, 0, w);
    graph_.add_dependency(begin[leaf], end[leaf]);
    if (!more_steps) continue;
    tstep[leaf] = graph_.add_task(timestep_type_, leaf, -1, 0, w);
    graph_.add_dependency(end[leaf], tstep[leaf]);
  }
  if (more_steps && scene_.time.global_timestep) {
    const TaskId global = graph_.add_task(global_dt_type_);
    for (auto leaf : active_leaves) graph_.add_dependency(tstep[leaf], global);
  }
  // An active proxy's accumulators are zeroed and its modules' per-particle updates made
  // (init_particle: e.g. the viscosity switch's step) as its owner makes them, from the same
  // values: the force tasks that read it wait for that (forces_end stays -1: no kick here).
  for (auto leaf : active_proxies_) begin[leaf] = graph_.add_task(init_type_, leaf, -1, 0, double(cells[leaf].size()));
  cell_changed_.assign(cells.size(), 0);
  // The receive task of each linked rank's fields, before the tasks reading its proxies.
  const std::vector<TaskId> proxy_ready = add_proxy_receives();
  for (std::size_t c = 0; c < proxy_ready.size(); ++c)
    if (proxy_ready[c] >= 0 && begin[c] >= 0) graph_.add_dependency(proxy_ready[c], begin[c]);  // an active proxy's init
  {
    StepTasks step{graph_, space_, ti,   active_leaves, cell_active, active_proxies_, begin, end,
                   tstep,  none,   scene_.time.global_timestep,       cell_changed_};
    step.proxy_ready = proxy_ready;
    step.candidate_pairs = step_pairs_;
    for (auto& m : modules_) m->add_tasks(step);
    run_graph("force", "force");
  }
  fields_in_flight_.complete();
  if (more_steps && scene_.time.global_timestep) agree_global_bin();
  // The new time bins, for the limiter of the neighbours on other ranks (received inside the
  // next graph where the fields travel asynchronously); everything when no opening kick
  // follows (the step's last sync).
  // (Nothing where no module reads anything of the proxies after their forces: an empty list
  // would send every field.)
  const bool wake_up_sync = opening && !wake_up_sync_fields_.empty();
  if (!opening)
    sync_proxies(Sync::changed);
  else if (wake_up_sync && async_fields_)
    post_proxy_fields(wake_up_sync_fields_);
  else if (wake_up_sync)
    sync_proxies(Sync::for_wake_up);

  // Phase 3: what reads the neighbours' new time bins (the limiter's wake-up), opening kick.
  if (opening) {
    graph_.clear();
    std::vector<TaskId> kick1(cells.size(), -1);
    for (auto leaf : active_leaves) kick1[leaf] = graph_.add_task(kick1_type_, leaf, -1, 0, double(cells[leaf].size()));
    StepTasks step{graph_, space_, ti,    active_leaves, cell_active, active_proxies_, none, none,
                   none,   kick1,  scene_.time.global_timestep,        cell_changed_};
    const std::vector<TaskId> ready = wake_up_sync ? add_proxy_receives() : std::vector<TaskId>{};
    step.proxy_ready = ready;
    for (auto& m : modules_) m->add_post_timestep_tasks(step);
    run_graph("kick", "opening kick");
    fields_in_flight_.complete();
    // Active leaves were measured by their opening kick; inactive ones whose particles a task
    // woke up are measured now, for the next step's bounds and active leaves.
    for (std::size_t c = 0; c < cell_changed_.size(); ++c)
      if (cell_changed_[c]) {
        space_.measure_leaf(particles_, space::CellIndex(c));
        cell_changed_[c] = 0;
        mark_changed(space::CellIndex(c));
      }
    sync_proxies(Sync::kicked);
  }
  timers_.busy_fraction = wall_ns_ > 0 ? double(busy_ns_) / double(wall_ns_) : 0;
}

IntegerTime Engine::next_step_end() const {
  // Every leaf's earliest step end is kept by the tasks that change them (measure_leaf).
  const auto& leaves = space_.leaves();
  const IntegerTime end = scheduler_->parallel_for().reduce(
      leaves.size(), 256, timestep::kMaxTicks,
      [&](std::size_t first, std::size_t last) {
        IntegerTime e = timestep::kMaxTicks;
        for (std::size_t k = first; k < last; ++k) {
          const auto& c = space_.cells()[leaves[k]];
          if (c.size() && space_.is_local(leaves[k])) e = std::min(e, c.ti_end_min);
        }
        return e;
      },
      [](IntegerTime a, IntegerTime b) { return std::min(a, b); });
  return comm_ == MPI_COMM_NULL ? end : domain::min_over_ranks(end, comm_);
}

void Engine::run_tasks(const char* phase, bool record, bool own_cells) {
  ScheduleOptions options{deterministic_, record, {}};
  if (!check_finite_) {
    scheduler_->run(graph_, options);
    return;
  }
  // Every value finite before the graph, so that the first task whose cells hold a non-finite
  // value afterwards is the one that wrote it: checked before the first graph, and after every
  // graph with a task that check_task does not cover (between graphs the engine only reorders
  // particles; one_step checks everything once more after the force tasks).
  if (!all_finite_) check_finite(std::string("found before the ") + phase + " tasks");
  all_finite_ = false;
  unchecked_tasks_.store(false, std::memory_order_relaxed);
  float_columns_.clear();
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles_.species[s];
    if (store.empty()) continue;
    for (Field f : store.fields())
      if (particles::info(f).type == particles::DataType::f64)
        for (int c = 0; c < particles::info(f).components; ++c)
          float_columns_.push_back({s, f, c, store.data<double>(f, c)});
  }
  tasks_own_cells_ = own_cells;
  options.after_task = [this](TaskId id, const Task& task) { check_task(id, task); };
  try {
    scheduler_->run(graph_, options);
  } catch (const TaskFailure& failure) {
    std::string what;
    try {
      std::rethrow_exception(failure.cause());
    } catch (const NonFiniteValue& e) {
      what = e.what();
    } catch (...) {
    }
    if (what.empty()) throw;  // the task's own error, unchanged
    fail_non_finite(what, "written by task " + failure.type_name() + " (" +
                              describe_cells(failure.ci(), failure.cj()) + ")");
  }
  if (unchecked_tasks_.load(std::memory_order_relaxed))
    check_finite(std::string("found after the ") + phase + " tasks (not in the cells of a checked task)");
  all_finite_ = true;
}

void Engine::start() {
  wall_start_ = std::chrono::steady_clock::now();
  std::ostringstream head;
  head << "banyan: " << (resumed_ ? "resuming " : "running ") << options_.scene_file << " -> "
       << options_.output_dir.string() << "\n  modules:";
  for (const auto& m : scene_.module_names()) head << " [" << m << "]";
  head << "\n  tasks:";
  for (const auto& t : task_type_names()) head << " " << t;
  head << "\n  threads " << options_.threads << (comm_ != MPI_COMM_NULL ? " per rank" : "") << "; SIMD "
       << simd::dispatched_target() << (deterministic_ ? "; deterministic" : "");
  if (!log_preamble_.empty()) run_log_ << log_preamble_ << (log_preamble_.back() == '\n' ? "" : "\n");
  log(head.str());
  log(offload_line_);
  if (comm_ != MPI_COMM_NULL)
    log("  MPI ranks " + std::to_string(ranks_) +
        (proxies_everywhere_
             ? ": every rank holds a copy of every particle (a module reads every particle: the direct gravity sum), "
               "memory per rank as on one rank"
             : ": each rank holds its top cells and copies of their foreign neighbours"));
  for (const auto& change : restart_changes_) log("  changed on restart: " + change);
  if (!resumed_)
    for (auto& store : particles_.species) {
      // No time bin yet: the largest, so that no neighbour's limiter reads a bin of 0.
      auto* bin = store.data<std::int8_t>(Field::time_bin);
      std::fill(bin, bin + store.size(), static_cast<std::int8_t>(timestep::kMaxTimeBins));
    }
  const bool trees = restored_space_.size() >= sizeof io::kCellTreesMagic &&
                     std::memcmp(restored_space_.data(), io::kCellTreesMagic, sizeof io::kCellTreesMagic) == 0;
  if (resumed_ && !restored_space_.empty() && (trees || comm_ != MPI_COMM_NULL)) {
    // A checkpoint of several ranks, or one rank's on several: its cells given to their owners.
    restore_space();
  } else if (resumed_ && !restored_space_.empty()) {
    // The cells of the interrupted run: the same cells, the same sums, the same bits.
    // Every leaf's tick, bounds and measurements come back as they were written.
    space_.deserialize(restored_space_);
    restored_space_.clear();
  } else {
    // Several ranks: each holds its slab of the initial conditions (ics::load_initial_conditions),
    // which goes to the owners of its top cells.
    rebuild_space(state_.ti_current);
  }
  for (auto& m : modules_) m->on_rebuild(space_), m->prepare_across_ranks(reducer_);
  last_cost_.clear();
  {
    long long n[2] = {0, 0};
    for (auto t : space_.top_cells())
      if (space_.is_local(t))
        for (int s = 0; s < 2; ++s) n[s] += static_cast<long long>(space_.cells()[t].count[s]);
    log("  particles: " + std::to_string(sum_over_ranks(n[0])) + " gas, " + std::to_string(sum_over_ranks(n[1])) +
        " collisionless");
  }
  if (resumed_) return;
  // Forces at time_begin for every particle (all are active at tick 0), then snapshot_0000 and
  // the first statistics row with the initial velocities, then the first half kick.
  find_active(0);
  run_force_graph(0, true);
  check_finite("after the initial forces");
  state_.ti_next_snapshot = 0;
  state_.ti_next_statistics = 0;
  write_outputs_at(0, false, true);
  graph_.clear();
  for (auto leaf : space_.leaves())
    if (space_.cells()[leaf].size() && space_.is_local(leaf)) graph_.add_task(kick1_type_, leaf);
  run_tasks("opening kick", false, true);
  sync_proxies(Sync::everything);
}

void Engine::one_step() {
  const auto t0 = std::chrono::steady_clock::now();
  timers_ = {};
  busy_ns_ = wall_ns_ = 0;
  // A dumped step: its drift graphs and passes outside the graphs are recorded too.
  const long long step = state_.step + 1;
  dump_step_ = dumps_step(step) ? step : -1;
  drift_dumps_ = 0;
  pass_log_.clear();
  dump_write_ns_ = 0;
  scheduler_->log_passes(dump_step_ >= 0 ? &pass_log_ : nullptr);
  const IntegerTime ti_end = next_step_end();
  // Snapshots that fall inside this step: drift everything to them (as SWIFT's drift_all).
  // Statistics rows wait for a step end where every particle is synchronised.
  while (state_.ti_next_snapshot > state_.ti_current && state_.ti_next_snapshot < ti_end)
    write_outputs_at(state_.ti_next_snapshot, false, false);
  find_active(ti_end);
  drift_for_step(ti_end);
  refresh_space(ti_end);
  last_dt_ = double(ti_end - state_.ti_current) * timeline_.time_base();
  state_.ti_current = ti_end;
  ++state_.step;
  long long updated = 0;
  for (auto leaf : active_leaves_) {
    const auto& c = space_.cells()[leaf];
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i)
        updated += is_active(particles_.species[s], i, ti_end);
  }
  updated = sum_over_ranks(updated);
  last_updated_ = updated;
  run_force_graph(ti_end, false);
  consider_repartition(double(updated) / double(std::max(1LL, total_particles())));
  check_finite("after the force tasks");
  const bool is_end = ti_end == timestep::kMaxTicks;  // the end of the run or of a segment
  const long long total = total_particles();
  total_particles_now_ = total;
  write_outputs_at(ti_end, is_end, updated == total);
  if (dump_step_ >= 0) {
    scheduler_->log_passes(nullptr);
    const std::string rank_suffix = file_rank_suffix();
    write_pass_csv(options_.output_dir / ("passes_" + std::to_string(dump_step_) + rank_suffix + ".csv"), pass_log_);
    // The time the step spent writing its dumps (part of its wall time in run.log).
    io::write_text_atomic(options_.output_dir / ("dump_" + std::to_string(dump_step_) + rank_suffix + ".csv"),
                          "write_ns\n" + std::to_string(dump_write_ns_) + "\n");
    dump_step_ = -1;
  }

  timers_.step_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double wall = session_seconds();
  const double frac = run_fraction();
  const double done = frac - session_start_fraction_;
  const double eta = done > 0 ? wall / done * (1 - frac) : NAN;
  char line[400];
  std::snprintf(
      line, sizeof line,
      "step %6lld  t=%.6e  dt=%.3e  updated %8lld/%zu  %.3e s/step  ETA %s  tasks %zu  busy %3.0f%%  "
      "rebuild %.3f s%s",
      state_.step, time(), last_dt_, last_updated_, static_cast<std::size_t>(total), timers_.step_seconds,
      format_duration(eta).c_str(), timers_.tasks, 100.0 * timers_.busy_fraction, timers_.rebuild_seconds,
      timers_.rebuilt ? " (rebuilt)" : "");
  const bool show = wall - last_progress_wall_ >= 1.0 || finished() || state_.step <= 1;
  if (show) last_progress_wall_ = wall;
  log(line, show);
}

bool Engine::finished() const {
  return state_.ti_current == timestep::kMaxTicks && !(timeline_.time_end < scene_.time.time_end);
}

double Engine::run_fraction() const {
  return (time() - scene_.time.time_begin) / (scene_.time.time_end - scene_.time.time_begin);
}

void Engine::begin() {
  if (begun_) return;
  begun_ = true;
  start();
  session_start_fraction_ = run_fraction();
}

bool Engine::advance() {
  begin();
  if (finished()) return false;
  if (state_.ti_current == timestep::kMaxTicks) begin_segment();
  one_step();
  return !finished();
}

void Engine::finish() {
  write_checkpoint();  // after the last snapshot is in place (wait_for_outputs)
  log_rank_times();
  if (offload::runtime().placement != offload::Placement::cpu) {
    offload::Counters c = offload::counters();  // summed over the ranks
    for (int k = 0; k < 4; ++k)
      c.launches[k] = std::uint64_t(sum_over_ranks((long long)c.launches[k])),
      c.targets[k] = std::uint64_t(sum_over_ranks((long long)c.targets[k]));
    c.kept = std::uint64_t(sum_over_ranks((long long)c.kept));
    log(offload::summary(c) + (ranks_ > 1 ? " (all ranks)" : ""));
  }
  log("done: " + std::to_string(state_.step) + " steps to t=" + std::to_string(time()));
}

StopReason Engine::run() {
  begin();
  const double delta_hours = scene_.params.get_real("Restarts", "delta_hours");
  const double max_hours = scene_.params.get_real("Restarts", "max_run_hours");
  const auto stop_file = options_.output_dir / "stop";
  while (!finished()) {
    if (!advance()) break;
    // Every rank takes the same decision (rank 0's clock and folder decide).
    const bool stop_requested = any_rank(rank_ == 0 && std::filesystem::exists(stop_file));
    const bool out_of_time = any_rank(rank_ == 0 && max_hours > 0 && session_seconds() >= max_hours * 3600.0);
    if (stop_requested || out_of_time) {
      write_checkpoint();
      if (stop_requested) std::filesystem::remove(stop_file);
      const std::string why = stop_requested ? "stop file found" : "Restarts:max_run_hours reached";
      const std::string at = " at step " + std::to_string(state_.step) + ", t=" + std::to_string(time());
      if (scene_.params.get_bool("Restarts", "enable")) {
        std::string resume = "banyan run " + options_.scene_file + " --restart " + options_.output_dir.string();
        for (const auto& o : options_.overrides) resume += " -P " + o;
        log(why + ": checkpoint written" + at + "; resume with: " + resume);
      } else {
        log(why + ": stopped" + at + " without a checkpoint (Restarts:enable: false): the run cannot be resumed");
      }
      return stop_requested ? StopReason::stop_file : StopReason::max_run_hours;
    }
    if (any_rank(rank_ == 0 && wall_at_start_ + session_seconds() - last_checkpoint_wall_ >= delta_hours * 3600.0))
      write_checkpoint();
  }
  finish();
  return StopReason::finished;
}

}  // namespace banyan::engine
