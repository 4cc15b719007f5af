// The engine's outputs between steps: particles predicted to an output time, statistics rows,
// snapshots and checkpoints (engine.h; the step loop is engine.cpp).
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>

#include <mpi.h>

#include "base/mpi.h"
#include "engine/engine.h"
#include "offload/kernels.h"
#include "io/snapshot.h"
#include "simd/kernels.h"

namespace banyan::engine {

using particles::Field;
using timestep::IntegerTime;
using timestep::next_output_tick;


void Engine::predict(IntegerTime ti, particles::Particles& p) const {
  for (int s = 0; s < particles::kSpeciesCount; ++s) predict_range(ti, p, s, 0);
}

void Engine::predict_range(IntegerTime ti, particles::Particles& p, int s, std::size_t first) const {
  auto& store = p.species[s];
  const auto& from = particles_.species[s];
  if (store.empty()) return;
  const std::size_t last = first + store.size();
  // At time_end every particle has had its closing kick and no opening one: v is v(t).
  const bool synchronised = ti == timestep::kMaxTicks;
  // Between its kicks a particle carries its mid-step velocity; at time t it moves with
  // v(t) = v_half + a (t - t_mid), t_mid the middle of [ti_begin, ti_end] (the leapfrog's
  // second-order prediction). Outputs at a step boundary are taken after the opening kick.
  const bool periodic = scene_.boundary == scene::Boundary::periodic;
  // Leaves not drifted to ti: their particles moved at v_half since the leaf's tick (read from
  // particles_: where p is particles_, before its velocities are predicted below).
  if (store.has(Field::coordinates))
    for (auto leaf : space_.leaves()) {
      const auto& c = space_.cells()[leaf];
      const std::size_t a = std::max(first, c.first[s]), b = std::min(last, c.first[s] + c.count[s]);
      if (c.ti_drift == ti || a >= b) continue;
      const double dt = double(ti - c.ti_drift) * timeline_.time_base();
      for (int d = 0; d < scene_.dimension; ++d) {
        double* x = store.data<double>(Field::coordinates, d) - first;
        const double* v = from.data<double>(Field::velocities, d);
        for (std::size_t i = a; i < b; ++i) x[i] += v[i] * dt;
      }
    }
  const auto* begin = from.data<std::int64_t>(Field::ti_begin) + first;
  const auto* end = from.data<std::int64_t>(Field::ti_end) + first;
  const bool predict_u = store.has(Field::internal_energy) && from.has(Field::internal_energy_rate);
  auto since_mid = [&](std::size_t i) {
    return (double(ti - begin[i]) - 0.5 * double(end[i] - begin[i])) * timeline_.time_base();
  };
  if (predict_u && !synchronised) {
    double* u = store.data<double>(Field::internal_energy);
    const double* u_dt = from.data<double>(Field::internal_energy_rate) + first;
    for (std::size_t i = 0; i < store.size(); ++i) u[i] = std::max(0.0, u[i] + u_dt[i] * since_mid(i));
  }
  for (int d = 0; d < 3; ++d) {
    if (store.has(Field::velocities) && !synchronised) {
      double* v = store.data<double>(Field::velocities, d);
      const double* a = from.data<double>(Field::acceleration, d) + first;
      for (std::size_t i = 0; i < store.size(); ++i) v[i] += a[i] * since_mid(i);
    }
    if (periodic && d < scene_.dimension && store.has(Field::coordinates)) {
      double* x = store.data<double>(Field::coordinates, d);
      const double L = scene_.box_size[d];
      for (std::size_t i = 0; i < store.size(); ++i) {
        if (x[i] >= 0 && x[i] < L) continue;
        const double y = x[i] - L * std::floor(x[i] / L);
        x[i] = y >= L ? 0 : y;
      }
    }
  }
}

std::vector<double> Engine::values_at_time(int species, Field field) const {
  const auto& from = particles_.species[species];
  // predict() predicts u beside v: the copy holds both (and the field asked for).
  std::vector<Field> fields = {field};
  for (Field f : {Field::velocities, Field::internal_energy})
    if (f != field && from.has(f) && from.has(field)) fields.push_back(f);
  particles::Particles copy;
  copy.species[species] = particles::ParticleStore(from.species(), fields);
  copy.species[species].resize(from.size());
  for (Field f : fields) std::memcpy(copy.species[species].bytes(f).data(), from.bytes(f).data(), from.bytes(f).size());
  predict(state_.ti_current, copy);
  const auto bytes = copy.species[species].bytes(field);
  std::vector<double> out(bytes.size() / sizeof(double));
  std::memcpy(out.data(), bytes.data(), bytes.size());
  return out;
}

namespace {
void add_to(GlobalStatistics& sum, const GlobalStatistics& s) {
  sum.e_kin += s.e_kin, sum.e_int += s.e_int, sum.e_pot += s.e_pot, sum.mass += s.mass;
  for (int d = 0; d < 3; ++d) sum.momentum[d] += s.momentum[d], sum.angular_momentum[d] += s.angular_momentum[d];
}
}  // namespace

GlobalStatistics Engine::statistics_at(IntegerTime ti) const {
  auto sum_over_ranks = [&](const GlobalStatistics& s) {
    if (comm_ == MPI_COMM_NULL) return s;
    // In MPI's order: the last bits depend on the rank count; the particles themselves do not.
    double v[10] = {s.e_kin, s.e_int, s.e_pot, s.momentum[0], s.momentum[1], s.momentum[2],
                    s.angular_momentum[0], s.angular_momentum[1], s.angular_momentum[2], s.mass};
    MPI_Allreduce(MPI_IN_PLACE, v, 10, MPI_DOUBLE, MPI_SUM, comm_);
    GlobalStatistics out;
    out.e_kin = v[0], out.e_int = v[1], out.e_pot = v[2];
    out.momentum = {v[3], v[4], v[5]};
    out.angular_momentum = {v[6], v[7], v[8]};
    out.mass = v[9];
    return out;
  };
  auto of = [&](const particles::Particles& p) {
    auto s = compute_statistics(p);
    for (const auto& m : modules_) s.e_pot += m->potential_energy(p);
    return s;
  };
  if (ti == 0 && state_.step == 0)
    return sum_over_ranks(comm_ == MPI_COMM_NULL ? of(particles_) : of(local_particles(particles_)));
  // This rank's particles (no proxies) predicted to ti, in pieces of at most kPiece: what
  // compute_statistics and the modules' potential_energy read, copied and predicted piece by
  // piece (a copy of the whole was as large as a fifth of a gravity run's memory), summed in a
  // fixed order (top cells, then pieces).
  constexpr std::size_t kPiece = 16384;
  constexpr Field kRead[] = {Field::masses, Field::coordinates, Field::velocities, Field::internal_energy,
                             Field::potential};
  GlobalStatistics total;
  particles::Particles piece;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& from = particles_.species[s];
    if (from.empty()) continue;
    std::vector<Field> fields;
    for (Field f : kRead)
      if (from.has(f)) fields.push_back(f);
    // This rank's ranges of species s, merged where they touch.
    std::vector<std::pair<std::size_t, std::size_t>> ranges;
    if (space_.top_cells().empty()) ranges.emplace_back(0, from.size());
    for (auto t : space_.top_cells()) {
      const auto& c = space_.cells()[t];
      if (!space_.is_local(t) || c.count[s] == 0) continue;
      if (!ranges.empty() && ranges.back().second == c.first[s])
        ranges.back().second += c.count[s];
      else
        ranges.emplace_back(c.first[s], c.first[s] + c.count[s]);
    }
    for (auto [a, b] : ranges)
      for (std::size_t first = a; first < b; first += kPiece) {
        const std::size_t n = std::min(kPiece, b - first);
        auto& to = piece.species[s];
        if (to.size() != n || to.fields() != fields) {
          to = particles::ParticleStore(from.species(), fields);
          to.resize(n);
        }
        for (Field f : fields) {
          const auto& fi = particles::info(f);
          const std::size_t elem = from.bytes(f).size() / (from.size() * std::size_t(fi.components));
          for (int c = 0; c < fi.components; ++c)
            std::memcpy(to.bytes(f).data() + c * n * elem, from.bytes(f).data() + (c * from.size() + first) * elem,
                        n * elem);
        }
        predict_range(ti, piece, s, first);
        add_to(total, of(piece));
      }
    piece.species[s] = particles::ParticleStore(from.species(), {});
  }
  return sum_over_ranks(total);
}

io::SnapshotInfo Engine::snapshot_info(double t) const {
  io::SnapshotInfo info;
  info.time = t;
  info.step = state_.step;
  info.output_index = state_.next_snapshot_index;
  info.simd_target = simd::dispatched_target();
  info.offload = offload::placement_name() +
                 (offload::runtime().placement == offload::Placement::device ? " (" + offload::build_targets() + ")" : "");
  for (const auto& m : modules_)
    if (!m->kernel_name().empty()) {
      info.kernel = std::string(m->kernel_name());
      info.kernel_support_factor = m->kernel_support_factor();
    }
  return info;
}

void Engine::write_snapshot_file(const std::filesystem::path& file) {
  begin();
  const IntegerTime ti = state_.ti_current;
  drift_all(ti);
  // (After begin() even at step 0 the opening kick was given: predicted back like any step.)
  write_snapshot_to(ti, file, false);
}

void Engine::write_snapshot(IntegerTime ti) {
  char name[64];
  std::snprintf(name, sizeof name, "%s_%04d.hdf5", scene_.params.get_string("Snapshots", "basename").c_str(),
                state_.next_snapshot_index);
  write_snapshot_to(ti, options_.output_dir / name, ti == 0 && state_.step == 0, true);
  log("snapshot " + std::string(name) + " at t=" + std::to_string(timeline_.time_of(ti)), false);
  ++state_.next_snapshot_index;
  state_.ti_next_snapshot = next_output_tick(timeline_, scene_.params.get_real("Snapshots", "time_first"),
                                             scene_.params.get_real("Snapshots", "delta_time"), ti);
}

void Engine::write_snapshot_to(IntegerTime ti, const std::filesystem::path& file, bool as_is, bool in_background) {
  const io::SnapshotInfo info = snapshot_info(timeline_.time_of(ti));
  const bool xdmf = scene_.params.get_bool("Snapshots", "xdmf");
  io::BackgroundCommit* commit = in_background ? &commits_ : nullptr;
  // Several ranks: this rank's particles (no proxies), written together in top-cell order, the
  // one-rank file (parallel_layout.h).
  auto write = [&](const particles::Particles& p, const io::FieldSource& source) {
    if (comm_ == MPI_COMM_NULL) return io::write_snapshot(file, scene_, p, info, xdmf, source, commit);
    io::write_snapshot(file, scene_, local_particles(p), info, xdmf, snapshot_layout(), source, commit);
  };
  // snapshot_0000 holds the initial velocities exactly (taken before the first half kick).
  if (as_is) return write(particles_, {});
  // The snapshot holds the particles predicted to ti, a block of rows at a time as the writer
  // asks for them (no copy of the particles, nor of the fields predict() changes). The
  // writer's row r of species s is particle ranges[s]'s index: this rank's top cells in
  // order, as local_particles() lays them out (one range on one rank).
  struct Range {
    std::size_t row, index, count;
  };
  std::array<std::vector<Range>, particles::kSpeciesCount> ranges;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    if (comm_ == MPI_COMM_NULL) {
      ranges[s].push_back({0, 0, particles_.species[s].size()});
      continue;
    }
    std::size_t row = 0;
    for (auto t : space_.top_cells()) {
      const auto& c = space_.cells()[t];
      if (!space_.is_local(t) || c.count[s] == 0) continue;
      ranges[s].push_back({row, c.first[s], c.count[s]});
      row += c.count[s];
    }
  }
  particles::Particles piece;
  const io::FieldSource predicted = [&](int s, Field f, std::size_t first, std::size_t rows, double* out) {
    if (f != Field::coordinates && f != Field::velocities && f != Field::internal_energy) return false;
    const auto& from = particles_.species[s];
    const std::size_t comps = particles::info(f).components;
    for (const Range& r : ranges[s]) {
      const std::size_t a = std::max(first, r.row), b = std::min(first + rows, r.row + r.count);
      if (a >= b) continue;
      const std::size_t index = r.index + (a - r.row), n = b - a;
      auto& store = piece.species[s];
      if (store.size() != n || store.fields() != std::vector<Field>{f}) {
        store = particles::ParticleStore(from.species(), {f});
        store.resize(n);
      }
      for (std::size_t c = 0; c < comps; ++c)
        std::memcpy(store.data<double>(f, int(c)), from.data<double>(f, int(c)) + index, n * sizeof(double));
      predict_range(ti, piece, s, index);
      for (std::size_t c = 0; c < comps; ++c)
        std::memcpy(out + c * rows + (a - first), store.data<double>(f, int(c)), n * sizeof(double));
    }
    return true;
  };
  write(particles_, predicted);
}

void Engine::write_statistics(IntegerTime ti) {
  const auto s = statistics_at(ti);  // collective on several ranks; rank 0 writes the row
  if (rank_ == 0)
    std::ofstream(options_.output_dir / "statistics.csv", std::ios::app) << statistics_csv_row(
        state_.step, timeline_.time_of(ti), last_dt_, s, last_updated_, wall_at_start_ + session_seconds());
  state_.ti_next_statistics = next_output_tick(timeline_, scene_.time.time_begin,
                                               scene_.params.get_real("Statistics", "delta_time"), ti);
}

void Engine::write_outputs_at(IntegerTime ti, bool is_end, bool synchronised) {
  // A row of statistics.csv only where every particle ends its step: then kinetic, internal
  // and potential energy are all of time ti, from the forces just computed (v and u predicted
  // back from the opening kick, or v(t) itself at the end). Inside a step a particle's
  // potential is that of its last force computation while its position has moved on: such
  // rows read errors up to 100 times larger (Evrard, 10^4 particles). A row is taken at the
  // first synchronised step end at or after its time: at least every dt_max (no bin is
  // longer), every step with global time-steps, and always at the end.
  if ((synchronised && state_.ti_next_statistics <= ti) || is_end) write_statistics(ti);
  if (state_.ti_next_snapshot == ti || is_end) {
    // A snapshot holds every particle's predicted density and smoothing length: drift all
    // (as SWIFT's drift_all).
    if (!(ti == 0 && state_.step == 0)) drift_all(ti);
    write_snapshot(ti);
  }
}

void Engine::wait_for_outputs() {
  mpi::agreed(comm_, [&] { commits_.wait(); });
}

void Engine::write_checkpoint() {
  // A checkpoint counts the snapshots written: they are in place first (also when none is
  // written, so that a run stopped here leaves them complete).
  wait_for_outputs();
  if (!scene_.params.get_bool("Restarts", "enable")) return;
  write_checkpoint_to(options_.output_dir / scene_.params.get_string("Restarts", "subdir"));
}

void Engine::write_checkpoint_to(const std::filesystem::path& dir) {
  double wall = wall_at_start_ + session_seconds();
  state_.wall_seconds = wall;
  if (comm_ != MPI_COMM_NULL) {
    // Rank 0's clock and statistics.csv: every part holds the same state.
    double head[2] = {wall, rank_ == 0 ? double(std::filesystem::file_size(options_.output_dir / "statistics.csv")) : 0};
    MPI_Bcast(head, 2, MPI_DOUBLE, 0, comm_);
    wall = state_.wall_seconds = head[0];
    state_.statistics_bytes = static_cast<std::uint64_t>(head[1]);
    write_checkpoint_parts(dir);
  } else {
    state_.statistics_bytes = std::filesystem::file_size(options_.output_dir / "statistics.csv");
    io::write_checkpoint(dir, scene_.params.to_yaml(), state_, particles_, space_.serialize());
  }
  last_checkpoint_wall_ = wall;
  log("checkpoint written at step " + std::to_string(state_.step) + ", t=" + std::to_string(time()), false);
}

void Engine::write_task_dump(long long step, const std::string& phase, std::span<const TaskRecord> records) {
  // Several ranks: each writes its own graphs and task records.
  const auto t0 = std::chrono::steady_clock::now();
  const std::string suffix = "_" + phase + file_rank_suffix() + ".csv";
  write_task_csv(options_.output_dir / ("tasks_" + std::to_string(step) + suffix), registry_, records);
  write_graph_csv(options_.output_dir / ("edges_" + std::to_string(step) + suffix), graph_);
  dump_write_ns_ += std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace banyan::engine
