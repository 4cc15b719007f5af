// The engine resumed: a run restarted from a checkpoint (which keys a restart may change, and
// how), and a time-line extended by a later TimeIntegration:time_end (engine.h; the step loop is
// engine.cpp).
#include <cstdlib>
#include <map>
#include <sstream>

#include "base/error.h"
#include "engine/engine.h"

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

}  // namespace banyan::engine
