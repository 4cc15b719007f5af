// The engine resumed: a run restarted from a checkpoint (which keys a restart may change, and
// how), the checkpoint's cell trees written and restored on any number of ranks, and a
// time-line extended by a later TimeIntegration:time_end (engine.h; the step loop is
// engine.cpp).
#include <mpi.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <map>
#include <sstream>

#include "base/byte_io.h"
#include "base/error.h"
#include "domain/cell_packets.h"
#include "domain/exchange.h"
#include "engine/engine.h"
#include "io/checkpoint.h"

namespace banyan::engine {

using particles::Field;
using timestep::IntegerTime;
using timestep::next_output_tick;

bool restart_may_change(std::string_view section, std::string_view key) {
  // What only decides what is written, when and where, or what is checked: the physics and
  // the time-line up to now stay those of the checkpoint. A later time_end appends a segment
  // to the time-line (Engine::begin_segment); from_checkpoint refuses an earlier one.
  return section == "Snapshots" || section == "Statistics" || section == "Restarts" ||
         (section == "TimeIntegration" && key == "time_end") ||
         (section == "Scheduler" && (key == "check_finite" || key == "dump_tasks" || key == "repartition_threshold"));
}

bool mid_run_may_change(std::string_view section, std::string_view key) {
  return (section == "SPH" && key == "CFL_condition") ||
         (section == "Gravity" && (key == "theta" || key == "max_relative_error"));
}

void Engine::end_every_step_at(IntegerTime ti) {
  for (auto& store : particles_.species) {
    if (store.empty()) continue;
    auto* begin = store.data<std::int64_t>(Field::ti_begin);
    auto* end = store.data<std::int64_t>(Field::ti_end);
    std::fill(begin, begin + store.size(), ti);
    std::fill(end, end + store.size(), ti);
    // As at a run's start: no neighbour's bin recorded yet (the next force loop records them).
    if (store.has(Field::min_neighbour_bin)) {
      auto* b = store.data<std::int8_t>(Field::min_neighbour_bin);
      std::fill(b, b + store.size(), static_cast<std::int8_t>(timestep::kMaxTimeBins));
    }
  }
}

void Engine::change_particles(const std::function<void(particles::Particles&)>& change) {
  const IntegerTime ti = state_.ti_current;
  if (!begun_ || !synchronised() || ti == timestep::kMaxTicks || comm_ != MPI_COMM_NULL)
    throw std::logic_error("Engine::change_particles: only at a step end where every particle ends its step, "
                           "before the end of the time-line, on one process");
  // Every particle's step began at ti (its opening kick given): back to v(t), u(t).
  drift_all(ti);
  predict(ti, particles_);
  change(particles_);
  // As at a run's start: every particle's step ends now; no neighbour's bin recorded yet.
  end_every_step_at(ti);
  for (auto leaf : space_.leaves()) {
    space_.measure_leaf(particles_, leaf);
    mark_changed(leaf);
  }
  log("particles changed between steps at step " + std::to_string(state_.step) + ", t=" + std::to_string(time()) +
          ": forces and time-steps of every particle computed again",
      false);
  find_active(ti);
  run_force_graph(ti, true);
  check_finite("after the forces of the changed particles");
  graph_.clear();
  for (auto leaf : space_.leaves())
    if (space_.cells()[leaf].size() && space_.is_local(leaf)) graph_.add_task(kick1_type_, leaf);
  run_tasks("opening kick", false, true);
  space_.bounds_at(ti, timeline_.time_base(), h_growth_bound_);
}

void Engine::change_parameters(const std::vector<std::string>& overrides) {
  // Validated as a whole first (types, ranges, the scene's cross-key rules): a refusal changes
  // nothing.
  auto params = scene::Parameters::from_string(scene_.params.to_yaml(), "-P", overrides);
  std::vector<std::string> keys;
  for (const auto& o : overrides) {
    const auto first = o.find(':'), second = first == std::string::npos ? first : o.find(':', first + 1);
    if (second == std::string::npos) throw InputError("-P " + o + ": expected Section:key:value");
    const std::string section = o.substr(0, first), key = o.substr(first + 1, second - first - 1);
    if (!restart_may_change(section, key) && !mid_run_may_change(section, key))
      throw InputError(section + ":" + key + " cannot change during a run (it is part of the physics or of the "
                       "time-line laid out so far); between steps only Snapshots:*, Statistics:*, Restarts:*, a "
                       "later TimeIntegration:time_end, Scheduler:check_finite, Scheduler:dump_tasks, "
                       "Scheduler:repartition_threshold, SPH:CFL_condition, Gravity:theta and "
                       "Gravity:max_relative_error may");
    keys.push_back(section + ":" + key);
  }
  auto scene = scene::Scene::from(std::move(params));
  if (scene.time.time_end < timeline_.time_end) {
    std::ostringstream os;
    os.precision(12);
    os << "TimeIntegration:time_end " << scene.time.time_end << " is before the end of the time-line laid out, "
       << timeline_.time_end << " (the run is at t=" << time() << ")";
    throw InputError(os.str());
  }
  const double snap_first = scene_.params.get_real("Snapshots", "time_first"),
               snap_delta = scene_.params.get_real("Snapshots", "delta_time"),
               stat_delta = scene_.params.get_real("Statistics", "delta_time");
  scene_ = std::move(scene);
  for (auto& m : modules_) m->on_parameters_changed(scene_);
  check_finite_ = scene_.params.get_bool("Scheduler", "check_finite");
  dump_tasks_every_ = static_cast<int>(scene_.params.get_int("Scheduler", "dump_tasks"));
  repartition_threshold_ = scene_.params.get_real("Scheduler", "repartition_threshold");
  // A changed cadence: the next outputs on the new grid, from now on (as a restart).
  if (scene_.params.get_real("Snapshots", "time_first") != snap_first ||
      scene_.params.get_real("Snapshots", "delta_time") != snap_delta)
    state_.ti_next_snapshot = next_output_tick(timeline_, scene_.params.get_real("Snapshots", "time_first"),
                                               scene_.params.get_real("Snapshots", "delta_time"), state_.ti_current);
  if (scene_.params.get_real("Statistics", "delta_time") != stat_delta)
    state_.ti_next_statistics = next_output_tick(timeline_, scene_.time.time_begin,
                                                 scene_.params.get_real("Statistics", "delta_time"), state_.ti_current);
  for (const auto& k : keys) log("changed between steps at step " + std::to_string(state_.step) + ": " + k, false);
}

Engine Engine::from_checkpoint(io::Checkpoint checkpoint, RunOptions options,
                               const std::vector<std::string>& overrides) {
  const auto requested = scene::Parameters::from_string(checkpoint.parameters_yaml, "-P", overrides);
  return from_checkpoint(std::move(checkpoint), std::move(options), requested);
}

Engine Engine::from_checkpoint(io::Checkpoint checkpoint, RunOptions options,
                               const scene::Parameters& requested) {
  auto params = scene::Parameters::from_string(checkpoint.parameters_yaml, "checkpoint parameters");
  const auto as_map = [](const scene::Parameters& p) {
    std::map<std::string, std::string> m;
    for (auto& [k, v] : p.all()) m.emplace(k, v);
    return m;
  };
  const auto old_values = as_map(params), new_values = as_map(requested);
  const std::string where =
      requested.origin() == "-P" ? "-P" : requested.origin() + " (the scene file or -P)";
  // Every key the restart gives (its scene file, its -P) against the checkpoint's value.
  std::vector<std::string> refused, changed;
  for (const auto& spec : scene::parameter_table()) {
    if (!requested.given(spec.section, spec.key)) continue;
    const std::string key = std::string(spec.section) + ":" + std::string(spec.key);
    const auto n = new_values.find(key);
    if (n == new_values.end()) continue;
    const auto o = old_values.find(key);
    const bool numeric = spec.type == scene::ParamType::real || spec.type == scene::ParamType::integer;
    if (o != old_values.end() &&
        (numeric ? std::strtod(o->second.c_str(), nullptr) == std::strtod(n->second.c_str(), nullptr)
                 : o->second == n->second))
      continue;
    const std::string was = o == old_values.end() ? "(not set)" : o->second;
    if (restart_may_change(spec.section, spec.key)) {
      params.set(spec.section, spec.key, n->second);
      changed.push_back(key + ": " + was + " -> " + n->second);
    } else {
      refused.push_back(key + " is " + was + " in the checkpoint and " + n->second + " in " + where);
    }
  }
  if (!refused.empty()) {
    std::string msg = "--restart: ";
    for (std::size_t k = 0; k < refused.size(); ++k) msg += (k ? "; " : "") + refused[k];
    msg +=
        ". A restart continues the checkpointed run and may change only TimeIntegration:time_end (later), "
        "Snapshots:*, Statistics:*, Restarts:*, Scheduler:check_finite, Scheduler:dump_tasks and "
        "Scheduler:repartition_threshold; give the "
        "checkpoint's value (see used_parameters.yml in the output folder) or start a new run";
    throw InputError(msg);
  }
  auto scene = scene::Scene::from(std::move(params));

  // The time-line: the checkpoint's ticks count in its current segment.
  auto& state = checkpoint.state;
  timestep::TimeLine segment;
  segment.time_begin = state.segment_end > state.segment_begin
                           ? state.segment_begin
                           : std::strtod(old_values.at("TimeIntegration:time_begin").c_str(), nullptr);
  segment.time_end = state.segment_end > state.segment_begin
                         ? state.segment_end
                         : std::strtod(old_values.at("TimeIntegration:time_end").c_str(), nullptr);
  state.segment_begin = segment.time_begin;
  state.segment_end = segment.time_end;
  const double now = segment.time_of(state.ti_current), end = scene.time.time_end;
  if (end < segment.time_end) {
    std::ostringstream os;
    os.precision(12);
    os << "--restart: TimeIntegration:time_end is " << end << " in " << where
       << ", before the end of the checkpoint's time-line, " << segment.time_end
       << "; the checkpoint is at t=" << now;
    if (end < now)
      os << ": a run cannot end before the time it has reached";
    else
      os << ": the time-line divides [" << segment.time_begin << ", " << segment.time_end << "] into 2^"
         << timestep::kMaxTimeBins
         << " ticks and the particles' steps are laid out on them; ending earlier would change them. "
         << "Resume to " << segment.time_end << " (or later), or start a new run from a snapshot";
    throw InputError(os.str());
  }
  // A changed cadence: the next outputs from now on the new grid (those due now are written).
  const auto old_real = [&](const char* key) { return std::strtod(old_values.at(key).c_str(), nullptr); };
  const double snap_first = scene.params.get_real("Snapshots", "time_first"),
               snap_delta = scene.params.get_real("Snapshots", "delta_time"),
               stat_delta = scene.params.get_real("Statistics", "delta_time");
  if (snap_first != old_real("Snapshots:time_first") || snap_delta != old_real("Snapshots:delta_time"))
    state.ti_next_snapshot = next_output_tick(segment, snap_first, snap_delta, state.ti_current);
  if (stat_delta != old_real("Statistics:delta_time"))
    state.ti_next_statistics = next_output_tick(segment, scene.time.time_begin, stat_delta, state.ti_current);
  return Engine(std::move(scene), std::move(checkpoint.particles), std::move(options), true, state,
                std::move(checkpoint.space_state), std::move(changed));
}

void Engine::begin_segment() {
  std::ostringstream os;
  os.precision(12);
  os << "TimeIntegration:time_end " << scene_.time.time_end
     << ": the time-line goes on from t=" << timeline_.time_end
     << " (a new segment: its own ticks, time bins from the time-step criteria)";
  log(os.str());
  // All particles ended their steps here (every leaf was active and drifted): the same tick
  // 0 of the new segment, as at a run's start after its first forces.
  drift_all(timestep::kMaxTicks);
  state_.segment_begin = timeline_.time_end;
  state_.segment_end = scene_.time.time_end;
  timeline_.time_begin = state_.segment_begin;
  timeline_.time_end = state_.segment_end;
  max_bin_ = timeline_.bin_for_dt(scene_.time.dt_max);
  state_.ti_current = 0;
  // (The limiter's record of the neighbours' bins counts in the old ticks: none yet.)
  end_every_step_at(0);
  space_.set_drifted(0);
  if (!rows_drift_.empty()) reset_rows_drift();
  // New time bins (as the first force graph's time-step tasks), then the opening kick.
  ti_force_ = 0;
  graph_.clear();
  std::vector<TaskId> tstep;
  for (auto leaf : space_.leaves())
    if (space_.cells()[leaf].size()) tstep.push_back(graph_.add_task(timestep_type_, leaf));
  if (scene_.time.global_timestep) {
    const TaskId global = graph_.add_task(global_dt_type_);
    for (TaskId t : tstep) graph_.add_dependency(t, global);
  }
  run_tasks("time-step", false, !scene_.time.global_timestep);
  if (scene_.time.global_timestep) agree_global_bin();
  graph_.clear();
  for (auto leaf : space_.leaves())
    if (space_.cells()[leaf].size()) graph_.add_task(kick1_type_, leaf);
  run_tasks("opening kick", false, true);
  sync_proxies(Sync::everything);  // new step ends, bins and velocities of every particle
  space_.bounds_at(0, timeline_.time_base(), h_growth_bound_);
  // Outputs after the segment's start (those at its start were the old segment's end).
  state_.ti_next_snapshot = next_output_tick(timeline_, scene_.params.get_real("Snapshots", "time_first"),
                                             scene_.params.get_real("Snapshots", "delta_time"), 0);
  state_.ti_next_statistics = next_output_tick(timeline_, scene_.time.time_begin,
                                               scene_.params.get_real("Statistics", "delta_time"), 0);
}

namespace {
constexpr const char* kTrees = "the checkpoint cell trees";
/// The header of a checkpoint's cell trees: the grid and the rebuild it was built by (written
/// field by field: the same bytes on every rank, no padding).
struct TreesHeader {
  space::TopGeometry grid;
  long long rebuilds = 0;
  double rebuild_radius = 0;
  static constexpr std::uint64_t kBytes = 3 * 4 + 6 * 8 + 8 + 8;
  void write(std::vector<std::byte>& out) const {
    put_bytes(out, grid.dims), put_bytes(out, grid.origin), put_bytes(out, grid.width);
    put_bytes(out, rebuilds), put_bytes(out, rebuild_radius);
  }
  void read(std::span<const std::byte>& in) {
    grid.dims = take_bytes<std::array<int, 3>>(in, kTrees);
    grid.origin = take_bytes<std::array<double, 3>>(in, kTrees);
    grid.width = take_bytes<std::array<double, 3>>(in, kTrees);
    rebuilds = take_bytes<long long>(in, kTrees);
    rebuild_radius = take_bytes<double>(in, kTrees);
  }
};
}  // namespace

void Engine::write_checkpoint_parts(const std::filesystem::path& dir) {
  std::vector<std::byte> trees(sizeof io::kCellTreesMagic);
  std::memcpy(trees.data(), io::kCellTreesMagic, sizeof io::kCellTreesMagic);
  const TreesHeader head{space_.top_geometry(), space_.rebuild_count(), space_.rebuild_radius()};
  put_bytes(trees, TreesHeader::kBytes);
  head.write(trees);
  // One record per top cell of this rank, in cell order, as local_particles() orders them.
  for (auto t : space_.top_cells()) {
    if (!space_.is_local(t)) continue;
    const auto& c = space_.cells()[t];
    const auto tree = space_.tree_of(t);
    put_bytes(trees, std::int32_t(t));
    for (int s = 0; s < particles::kSpeciesCount; ++s) put_bytes(trees, std::uint64_t(c.count[s]));
    put_bytes(trees, std::uint64_t(tree.size()));
    trees.insert(trees.end(), tree.begin(), tree.end());
  }
  io::write_checkpoint(dir, scene_.params.to_yaml(), state_, local_particles(particles_), trees,
                       io::checkpoint_part_name(rank_, ranks_));
  MPI_Barrier(comm_);  // every part is in place before the older checkpoint goes
  if (rank_ != 0) return;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    bool mine = false;
    for (int r = 0; r < ranks_ && !mine; ++r) mine = name == io::checkpoint_part_name(r, ranks_);
    if (!mine && (name == "checkpoint.bin" || (name.rfind("checkpoint_", 0) == 0 && name.size() > 4 &&
                                               name.compare(name.size() - 4, 4, ".bin") == 0)))
      std::filesystem::remove(e.path());
  }
}

void Engine::restore_space() {
  std::vector<domain::CellPacket> packets;
  TreesHeader head;
  std::span<const std::byte> in(restored_space_);
  if (in.size() >= sizeof io::kCellTreesMagic && std::memcmp(in.data(), io::kCellTreesMagic, sizeof io::kCellTreesMagic) == 0) {
    in = in.subspan(sizeof io::kCellTreesMagic);
    if (take_bytes<std::uint64_t>(in, kTrees) != TreesHeader::kBytes) throw InputError("checkpoint cell trees: unknown header");
    head.read(in);
    std::array<std::size_t, particles::kSpeciesCount> at{};
    while (!in.empty()) {
      domain::CellPacket p;
      p.top = take_bytes<std::int32_t>(in, kTrees);
      for (auto& c : p.count) c = take_bytes<std::uint64_t>(in, kTrees);
      const auto n = take_bytes<std::uint64_t>(in, kTrees);
      if (in.size() < n) throw InputError("checkpoint cell trees are truncated");
      p.tree.assign(in.begin(), in.begin() + std::ptrdiff_t(n));
      in = in.subspan(n);
      for (int s = 0; s < particles::kSpeciesCount; ++s)
        if (at[s] + p.count[s] > particles_.species[s].size())
          throw InputError("checkpoint cell trees hold more particles than the checkpoint");
      p.particles = domain::particle_bytes(particles_, at, p.count);
      for (int s = 0; s < particles::kSpeciesCount; ++s) at[s] += p.count[s];
      packets.push_back(std::move(p));
    }
  } else {
    // A one-rank checkpoint on several ranks: every rank read it whole and takes every
    // ranks-th top cell of its tree.
    space::Space whole(space_.settings());
    whole.deserialize(restored_space_);
    head = {whole.top_geometry(), whole.rebuild_count(), whole.rebuild_radius()};
    for (auto t : whole.top_cells()) {
      if (int(t) % ranks_ != rank_) continue;
      const auto& c = whole.cells()[t];
      domain::CellPacket p;
      p.top = t;
      for (int s = 0; s < particles::kSpeciesCount; ++s) p.count[s] = c.count[s];
      p.tree = whole.tree_of(t);
      p.particles = domain::particle_bytes(particles_, c.first, p.count);
      packets.push_back(std::move(p));
    }
  }
  restored_space_.clear();
  const std::size_t ntop = head.grid.cells();
  std::vector<domain::CellPacket> held;
  if (comm_ == MPI_COMM_NULL) {
    held = std::move(packets);
    std::sort(held.begin(), held.end(), [](const auto& a, const auto& b) { return a.top < b.top; });
    owner_.clear();
  } else {
    // Owners for this rank count, from the cells' particle counts; then each cell to its owner
    // and to every rank holding it as a proxy.
    std::vector<std::int64_t> counts(2 * ntop, 0);
    for (const auto& p : packets)
      for (int s = 0; s < particles::kSpeciesCount; ++s) counts[std::size_t(s) * ntop + std::size_t(p.top)] += std::int64_t(p.count[s]);
    MPI_Allreduce(MPI_IN_PLACE, counts.data(), int(counts.size()), MPI_INT64_T, MPI_SUM, comm_);
    partition_top_cells(head.grid, false, counts);
    const auto tg = domain::top_grid_of(space_.settings(), head.grid);
    std::vector<std::vector<std::int32_t>> recipients(ntop);
    for (std::size_t t = 0; t < ntop; ++t) recipients[t].push_back(owner_[t]);
    for (int r = 0; r < ranks_; ++r)
      for (const auto& link : domain::proxy_plan(tg, owner_, r, proxies_everywhere_).links)
        for (auto t : link.recv) recipients[std::size_t(t)].push_back(r);
    held = domain::route_packets(packets, recipients, comm_);
    proxies_ = domain::proxy_plan(tg, owner_, rank_, proxies_everywhere_);
  }
  particles::Particles restored;
  std::vector<std::vector<std::byte>> trees(ntop);
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    restored.species[s] = particles::ParticleStore(particles_.species[s].species(), particles_.species[s].fields());
  for (auto& p : held) {
    if (p.top < 0 || std::size_t(p.top) >= ntop || !trees[std::size_t(p.top)].empty())
      throw InputError("checkpoint cell trees: top cell " + std::to_string(p.top) + " twice or outside the grid");
    trees[std::size_t(p.top)] = std::move(p.tree);
  }
  domain::place_particles(restored, held);
  particles_ = std::move(restored);
  try {
    space_.restore(particles_, head.grid, space::Ownership{rank_, owner_, comm_ != MPI_COMM_NULL, proxies_everywhere_},
                   trees, head.rebuilds, head.rebuild_radius);
  } catch (const std::runtime_error& e) {
    throw InputError(std::string("checkpoint: ") + e.what());
  }
  index_top_cells();
  reset_rows_drift();
}

}  // namespace banyan::engine
