// The engine on several MPI ranks (engine.h): the domain decomposition and what keeps it exact.
//
// Each rank owns the top cells a METIS partition gives it, and stores beside its own particles
// proxies of the foreign top cells in their pair stencil (domain/proxy.h). A rank creates tasks
// only for its own active leaves, and its tasks write only its own cells; they read proxies
// exactly as local cells. Proxies are made equal to their owner's particles and cells, each
// time for the leaves that changed in the step (drifts, active leaves, wake-ups):
//   - at a rebuild (sent whole by the rank that held them, in the exchange that migrates the
//     particles to their new owners);
//   - after each density pass: the leaves' states (the measured h_max decides the next pass's
//     pairs and drifts), and of the fields the force loop reads (the modules' fields_read_across_
//     cells) those the density loop wrote (fields_written_before_forces; this rank's own drift
//     and init tasks make the others) — after the last pass they travel while the force graph
//     runs (recv_proxies);
//   - after the force graph: of the fields the limiter reads, the new time bins and step ends;
//   - after the opening kicks: every field of what changed (wake-ups, the forces' sums: the next
//     step's state) but what this rank makes itself of its active proxies (their init's
//     per-step updates, and their two kicks, which it replays: velocities, step ends, u), which
//     makes each proxy its owner's particles again.
// An active proxy's init tasks (init_forces, sph_density_init) run here too, on the same values
// as at its owner: their per-particle updates (the viscosity switch, first predicted
// velocities) are read by local neighbours. Between the syncs every rank drifts a proxy exactly
// as its owner drifts it: a leaf is drifted when it is active or paired with an active leaf,
// which both ranks see alike since the proxies' cell state (drift tick, step ends, bounds) is
// the owner's and active proxies are drifted as their owners drift them; a drift is the same
// arithmetic on the same values. A repartition takes effect at the next rebuild the cells need
// anyway, a checkpoint keeps each top cell's tree: neither changes the cells. Inside a top cell the particles are in ID order (Space::rebuild),
// pairs are oriented by top-cell index, and deterministic mode orders the writers of each cell by
// insertion: each particle's sums are added in the same order on any number of ranks, so a run
// in Scheduler:deterministic mode gives the same bits on 1, 2 or N ranks.
#include <mpi.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <sstream>

#include "base/mpi.h"
#include "domain/exchange.h"
#include "domain/partition.h"
#include "domain/top_exchange.h"
#include "engine/engine.h"

namespace banyan::engine {

using timestep::IntegerTime;

namespace {
bool same_grid(const space::TopGeometry& a, const space::TopGeometry& b) {
  return a.dims == b.dims && a.origin == b.origin && a.width == b.width;
}
}  // namespace

bool Engine::any_rank(bool value) const {
  if (comm_ == MPI_COMM_NULL) return value;
  int v = value ? 1 : 0, out = 0;
  MPI_Allreduce(&v, &out, 1, MPI_INT, MPI_MAX, comm_);
  return out != 0;
}

void Engine::Reducer::sum(std::span<std::int64_t> values) const {
  if (*comm == MPI_COMM_NULL || values.empty()) return;
  MPI_Allreduce(MPI_IN_PLACE, values.data(), int(values.size()), MPI_INT64_T, MPI_SUM, *comm);
}

void Engine::Reducer::max(std::span<double> values) const {
  if (*comm == MPI_COMM_NULL || values.empty()) return;
  MPI_Allreduce(MPI_IN_PLACE, values.data(), int(values.size()), MPI_DOUBLE, MPI_MAX, *comm);
}

double Engine::max_over_ranks(double value) const {
  if (comm_ == MPI_COMM_NULL) return value;
  double out = value;
  MPI_Allreduce(&value, &out, 1, MPI_DOUBLE, MPI_MAX, comm_);
  return out;
}

long long Engine::sum_over_ranks(long long value) const {
  if (comm_ == MPI_COMM_NULL) return value;
  long long out = value;
  MPI_Allreduce(&value, &out, 1, MPI_LONG_LONG, MPI_SUM, comm_);
  return out;
}

long long Engine::total_particles() const {
  if (comm_ == MPI_COMM_NULL) return static_cast<long long>(particles_.total());
  long long mine = 0;
  for (auto t : space_.top_cells())
    if (space_.is_local(t)) mine += static_cast<long long>(space_.cells()[t].size());
  return sum_over_ranks(mine);
}

void Engine::consider_repartition(double updated_fraction) {
  if (comm_ == MPI_COMM_NULL || !(repartition_threshold_ > 0) || repartition_pending_) return;
  // This step's task time per rank (all threads): what a slow rank makes the others wait for.
  const double mine = 1e-9 * double(busy_ns_);
  std::vector<double> costs(std::size_t(ranks_), 0.0);
  MPI_Allgather(&mine, 1, MPI_DOUBLE, costs.data(), 1, MPI_DOUBLE, comm_);
  const auto d = domain::decide_repartition(costs, repartition_threshold_, updated_fraction);
  if (!d.repartition) return;
  repartition_pending_ = true;
  std::ostringstream os;
  os.precision(3);
  os << "repartition after step " << state_.step << ": task time per rank (max - min) / mean " << d.balance << " > "
     << repartition_threshold_ << " (Scheduler:repartition_threshold), max / mean " << d.max_over_mean;
  log(os.str(), false);
}

void Engine::partition_top_cells(const space::TopGeometry& grid, bool measured, std::vector<std::int64_t> all,
                                 const particles::RowRanges* own) {
  // Vertex weights, summed over the ranks from each rank's own particles (the proxies are
  // counted by their owners): two constraints, the particle count (as SWIFT's initial
  // partition: what a step updating every particle costs, and the memory) and the expected
  // work, each particle weighted by how often its time bin is active (2^(b_max - b): one on
  // the deepest bins of a blast is updated 2^k times as often as one k bins above it). With
  // particles alone, one rank of a Sedov blast had 1.7x the other's force work (the hot
  // centre's many small steps); with the work alone, one rank held the centre's 7 % of the
  // particles and idled through the steps that update every particle. Before the first step
  // every particle is on the same bin and the two are one. Edges: the pair stencil. There is no
  // ParMETIS in Debian: the whole top-level graph is partitioned with METIS, as SWIFT does
  // without ParMETIS, its METIS calls spread over the ranks (below).
  const auto tg = domain::top_grid_of(space_.settings(), grid);
  // fn(species, row, time bin, position) for every particle this rank owns (the proxies are
  // counted by their owners).
  auto each_particle = [&](auto&& fn) {
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const auto& store = particles_.species[s];
      if (store.empty()) continue;
      const double* x[3] = {store.data<double>(particles::Field::coordinates, 0),
                            store.data<double>(particles::Field::coordinates, 1),
                            store.data<double>(particles::Field::coordinates, 2)};
      const auto* bin = store.data<std::int8_t>(particles::Field::time_bin);
      auto rows = [&](std::size_t first, std::size_t last) {
        for (std::size_t i = first; i < last; ++i) fn(s, i, int(bin[i]), std::array<double, 3>{x[0][i], x[1][i], x[2][i]});
      };
      if (own)
        for (const auto& [first, last] : (*own)[std::size_t(s)]) rows(first, last);
      else
        rows(0, store.size());
    }
  };
  // Each owned particle's cell of the new grid, found once (by row).
  std::array<std::vector<std::uint32_t>, particles::kSpeciesCount> new_cell;
  for (int s = 0; s < particles::kSpeciesCount; ++s) new_cell[std::size_t(s)].resize(particles_.species[s].size());
  each_particle([&](int s, std::size_t i, int, const auto& at) { new_cell[std::size_t(s)][i] = std::uint32_t(tg.cell_of(at)); });
  // fn(species, top cell of the new grid) for every particle this rank owns.
  auto each_particle_cell = [&](auto&& fn) {
    each_particle([&](int s, std::size_t i, int, const auto&) { fn(s, std::size_t(new_cell[std::size_t(s)][i])); });
  };
  std::vector<double> work;
  bool carried = false;  // the work weights carry the last grid's measured task time
  if (all.empty()) {
    int b_max = 0;
    each_particle([&](int, std::size_t, int b, const auto&) { b_max = std::max(b_max, b); });
    MPI_Allreduce(MPI_IN_PLACE, &b_max, 1, MPI_INT, MPI_MAX, comm_);
    auto bin_work = [&](int b) { return std::ldexp(1.0, b_max - std::min(b, b_max)); };
    // A new grid after steps were measured on the last one: each particle's expected work is
    // scaled by its last top cell's measured task time per unit of expected work, so that the
    // new grid's weights carry what was measured (a gravity walk's cost is not the same for
    // every particle, nor a blast's force loop; with the time bins alone, the ranks of an
    // Evrard collapse differed by 16 % in walk time after every grid change, which are the
    // rebuilds where a pending repartition would have taken effect).
    std::vector<double> last_cost, last_work;
    const auto last = domain::top_grid_of(space_.settings(), owner_grid_);
    std::array<std::vector<std::uint32_t>, particles::kSpeciesCount> last_cell;  // by row, when carried
    if (!measured && !owner_.empty() && top_cost_.size() == last.cells()) {
      last_cost = top_cost_;
      MPI_Allreduce(MPI_IN_PLACE, last_cost.data(), int(last_cost.size()), MPI_DOUBLE, MPI_SUM, comm_);
      MPI_Bcast(last_cost.data(), int(last_cost.size()), MPI_DOUBLE, 0, comm_);
      if (std::accumulate(last_cost.begin(), last_cost.end(), 0.0) > 0) {
        last_work.assign(last.cells(), 0.0);
        for (int s = 0; s < particles::kSpeciesCount; ++s) last_cell[std::size_t(s)].resize(particles_.species[s].size());
        each_particle([&](int s, std::size_t i, int b, const auto& at) {
          const auto o = std::uint32_t(last.cell_of(at));
          last_cell[std::size_t(s)][i] = o;
          last_work[o] += bin_work(b);
        });
        MPI_Allreduce(MPI_IN_PLACE, last_work.data(), int(last_work.size()), MPI_DOUBLE, MPI_SUM, comm_);
        MPI_Bcast(last_work.data(), int(last_work.size()), MPI_DOUBLE, 0, comm_);
        carried = true;
      }
    }
    std::vector<std::int64_t> mine(2 * grid.cells(), 0);
    work.assign(grid.cells(), 0.0);
    all.assign(2 * grid.cells(), 0);
    each_particle([&](int s, std::size_t i, int b, const auto&) {
      const std::size_t c = new_cell[std::size_t(s)][i];
      ++mine[std::size_t(s) * grid.cells() + c];
      double w = bin_work(b);
      if (carried) {
        const std::size_t o = last_cell[std::size_t(s)][i];
        w *= last_cost[o] / last_work[o];  // last_work[o] > 0: this particle is in it
      }
      work[c] += w;
    });
    MPI_Allreduce(mine.data(), all.data(), int(all.size()), MPI_INT64_T, MPI_SUM, comm_);
    MPI_Allreduce(MPI_IN_PLACE, work.data(), int(work.size()), MPI_DOUBLE, MPI_SUM, comm_);
  }
  // Measured weights: each top cell's task time, summed over the ranks that ran its tasks.
  std::vector<double> cost;
  if (measured) {
    cost = top_cost_;
    MPI_Allreduce(MPI_IN_PLACE, cost.data(), int(cost.size()), MPI_DOUBLE, MPI_SUM, comm_);
  }
  // Every rank partitions the same graph, so that the METIS calls can run on different ranks
  // at once (below); the weights as rank 0 has them, in case a reduction rounded differently
  // elsewhere.
  if (!work.empty()) MPI_Bcast(work.data(), int(work.size()), MPI_DOUBLE, 0, comm_);
  if (!cost.empty()) MPI_Bcast(cost.data(), int(cost.size()), MPI_DOUBLE, 0, comm_);
  // The METIS calls of domain::partition (k-way and recursive bisection for few ranks, each
  // plain and along the present borders), dealt out to the ranks back and forth (0, 1, …,
  // R - 1, R - 1, …, 0, …), each result then broadcast from its rank: the same owners and the
  // same choice as one rank making every call, in the time of one call where there are as
  // many ranks as calls. Dealt in turn, two ranks made both k-way calls on one rank, which
  // with two constraints take 2–3x a bisection's time (tests/bench/README.md). A call that
  // fails fails on every rank, with its message (mpi::agreed).
  const auto rank_of_call = [r = std::size_t(ranks_)](std::size_t i) {
    const std::size_t round = i / r, place = i % r;
    return int(round % 2 == 0 ? place : r - 1 - place);
  };
  const domain::MetisRunner metis_on_ranks = [&](std::size_t calls,
                                                 const std::function<domain::MetisResult(std::size_t)>& call) {
    std::vector<domain::MetisResult> results(calls);
    mpi::agreed(comm_, [&] {
      for (std::size_t i = 0; i < calls; ++i)
        if (rank_of_call(i) == rank_) results[i] = call(i);
    });
    for (std::size_t i = 0; i < calls; ++i) {
      const int from = rank_of_call(i);
      auto& r = results[i];
      r.owner.resize(grid.cells());
      std::int64_t tail[2] = {r.objval, r.moved_cells};
      MPI_Bcast(r.owner.data(), int(r.owner.size()), MPI_INT32_T, from, comm_);
      MPI_Bcast(tail, 2, MPI_INT64_T, from, comm_);
      r.objval = tail[0], r.moved_cells = int(tail[1]);
    }
    return results;
  };
  // Where the particles are now: per cell of the new grid, the rank holding most of them and
  // how many (MPI_MAXLOC: the lowest such rank), so that METIS's result can be chosen among
  // those cutting about as little by the particles it leaves in place (domain::partition).
  std::vector<std::int32_t> holder;
  std::vector<std::int64_t> held;
  if (!owner_.empty()) {
    struct LongInt {
      long count;
      int rank;
    };
    std::vector<LongInt> most(grid.cells(), LongInt{0, rank_});
    each_particle_cell([&](int, std::size_t c) { ++most[c].count; });
    MPI_Allreduce(MPI_IN_PLACE, most.data(), int(most.size()), MPI_LONG_INT, MPI_MAXLOC, comm_);
    holder.resize(grid.cells()), held.resize(grid.cells());
    for (std::size_t c = 0; c < grid.cells(); ++c) holder[c] = most[c].rank, held[c] = most[c].count;
  }
  std::vector<std::int32_t> owner(grid.cells(), 0);
  std::string error, report;
  domain::PartitionReport part_report;
  {
    try {
      auto graph = domain::grid_graph(grid.dims, space_.settings().dimension, space_.settings().periodic,
                                      std::span(all).first(grid.cells()), std::span(all).subspan(grid.cells()));
      // Two constraints: the particles (what a step that updates every particle costs, and the
      // memory) and the expected work (the deepest bins' particles, which the many small steps
      // update); measured, the task time (over every step since the last partition) and the
      // particles.
      if (measured) {
        graph.second_weight = graph.vertex_weight;
        graph.vertex_weight = cost;
      } else if (!work.empty()) {
        graph.second_weight = work;
      }
      // A new grid of the same particles (an open box's, or larger cells as smoothing lengths
      // grow): first the previous owners, cell by cell at each new cell's centre, kept when
      // every rank has particles and both weights are within Scheduler:repartition_threshold
      // of balance (a measured imbalance repartitions later). A fresh METIS partition of
      // another grid is cut elsewhere and moves about half of all particles. (Moving border
      // cells until the old owners were balanced, as ParMETIS's adaptive repartitioning does,
      // was tried: it moved fewer particles, but the ragged borders it left cut more and held
      // more proxies, and a Sedov run took 1.1x the time; tests/bench/README.md.)
      bool inherited = false;
      if (!measured && !owner_.empty()) {
        const auto old = domain::top_grid_of(space_.settings(), owner_grid_);
        for (std::size_t c = 0; c < grid.cells(); ++c) {
          const std::array<std::size_t, 3> idx{c % std::size_t(grid.dims[0]),
                                               (c / std::size_t(grid.dims[0])) % std::size_t(grid.dims[1]),
                                               c / (std::size_t(grid.dims[0]) * std::size_t(grid.dims[1]))};
          std::array<double, 3> centre{};
          for (int d = 0; d < 3; ++d) centre[d] = grid.origin[d] + (double(idx[d]) + 0.5) * grid.width[d];
          owner[c] = owner_[old.cell_of(centre)];
        }
        part_report = domain::evaluate(graph, owner, ranks_);
        bool every_rank = part_report.part_particles.size() == std::size_t(ranks_);
        for (auto n : part_report.part_particles) every_rank = every_rank && n > 0;
        inherited = every_rank && part_report.metis_imbalance <= 1 + repartition_threshold_;
        if (inherited) part_report.method = "previous";
      }
      if (!inherited) {
        domain::PartitionOptions options;
        options.nparts = ranks_;
        if (!holder.empty()) options.holder = holder, options.held = held;
        auto part = domain::partition(graph, options, metis_on_ranks);
        owner = part.owner;
        part_report = part.report;
      }
    } catch (const std::exception& e) {
      error = e.what();
    }
  }
  mpi::broadcast_string(error, 0, comm_);
  if (!error.empty())
    throw InputError("the top-level cells cannot be partitioned over " + std::to_string(ranks_) + " ranks: " + error);
  MPI_Bcast(owner.data(), int(owner.size()), MPI_INT32_T, 0, comm_);
  // METIS numbers its parts arbitrarily: part p goes to the rank that holds most of its particles
  // now (greedily, the largest overlaps first), so that a new grid or a repartition moves only
  // the particles whose part changed, not every particle whose part was renumbered.
  const auto ranks = std::size_t(ranks_);
  std::vector<std::int64_t> overlap(ranks * ranks, 0);  // [holder rank][part]
  each_particle_cell([&](int, std::size_t c) { ++overlap[std::size_t(rank_) * ranks + std::size_t(owner[c])]; });
  MPI_Allreduce(MPI_IN_PLACE, overlap.data(), int(overlap.size()), MPI_INT64_T, MPI_SUM, comm_);
  std::int64_t staying = 0;
  const auto rank_of_part = domain::ranks_of_parts(overlap, ranks, &staying);
  for (auto& o : owner) o = rank_of_part[std::size_t(o)];
  if (rank_ == 0) {
    std::vector<double> per_rank(ranks, 0);
    for (std::size_t p = 0; p < ranks && p < part_report.part_particles.size(); ++p)
      per_rank[std::size_t(rank_of_part[p])] = double(part_report.part_particles[p]);
    std::ostringstream os;
    os.precision(4);
    os << (measured ? "repartition: " : "partition: ") << grid.dims[0] << "x" << grid.dims[1] << "x" << grid.dims[2]
       << " top cells over " << ranks_ << " ranks ("
       << (part_report.method == "previous"
               ? std::string("the previous grid's owners")
               : "METIS " + part_report.method + (part_report.along_borders ? " along the present borders" : ""))
       << (measured  ? ", measured task time"
           : carried ? ", particles by time bin and the last grid's task time"
           : work.empty() ? ", particle counts"
                          : ", particles by time bin")
       << "), edge cut " << part_report.cut_weight << " ("
       << 100 * part_report.cut_fraction << " %), imbalance " << part_report.imbalance << ", particles per rank";
    for (auto n : per_rank) os << " " << n;
    os << "; " << staying << " stay on their rank";
    report = os.str();
  }
  owner_ = std::move(owner);
  owner_grid_ = grid;
  top_cost_.assign(grid.cells(), 0.0);
  if (rank_ == 0) log(report);
}

void Engine::rebuild_space(IntegerTime ti) {
  step_pairs_.clear();  // of the cells before
  if (comm_ == MPI_COMM_NULL) {
    space_.rebuild(particles_, interaction_radius(), ti);
    if (!rows_drift_.empty()) reset_rows_drift();  // kept after a restored checkpoint: the cells are new
    return;
  }
  // 1. This rank's own particles: the rows of its top cells (all it holds before the first
  // build); the rest are the proxies of the last build, kept below where they stay proxies.
  domain::HeldBefore before;
  const bool built = !space_.top_cells().empty() && owner_.size() == space_.top_cells().size();
  const auto& tops = space_.top_cells();
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    if (tops.empty()) before.own[s] = {{0, particles_.species[s].size(), -1}};
    for (std::size_t t = 0; t < tops.size(); ++t) {
      const auto& c = space_.cells()[tops[t]];
      if (!c.count[s]) continue;
      const domain::HeldBefore::Rows rows{c.first[s], c.first[s] + c.count[s], std::int32_t(t)};
      (space_.is_local(tops[t]) ? before.own[s] : before.proxies[s]).push_back(rows);
    }
  }
  particles::RowRanges own;
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    for (const auto& rows : before.own[s]) own[s].push_back({rows.first, rows.last});
  if (built) {
    before.owner = owner_;
    before.holders = domain::proxy_ranks(domain::top_grid_of(space_.settings(), owner_grid_), owner_, ranks_,
                                         proxies_everywhere_);
  }
  // 2. The grid from every rank's particles: exact reductions, so every rank computes its bits.
  space::GridInputs in = space_.grid_inputs(particles_, interaction_radius(&own), &own);
  space::GridInputs global = in;
  MPI_Allreduce(in.lo.data(), global.lo.data(), 3, MPI_DOUBLE, MPI_MIN, comm_);
  MPI_Allreduce(in.hi.data(), global.hi.data(), 3, MPI_DOUBLE, MPI_MAX, comm_);
  MPI_Allreduce(&in.particles, &global.particles, 1, MPI_UINT64_T, MPI_SUM, comm_);
  global.interaction_radius = max_over_ranks(in.interaction_radius);
  const auto grid = space::Space::top_grid(space_.settings(), global);
  // 3. Owners: partitioned again when the grid changed (an open box's grid follows its particles).
  if (owner_.empty() || !same_grid(grid, owner_grid_)) {
    partition_top_cells(grid, false, {}, &own);
  } else if (repartition_pending_) {
    partition_top_cells(grid, true, {}, &own);
    ++repartitions_;
  }
  repartition_pending_ = false;
  // 4. One exchange: each own particle to its cell's owner and to the ranks that hold the cell
  // as a proxy, except those that hold it as a proxy already (migration and proxies together;
  // the other old proxies dropped). Unsorted:
  // Space::rebuild puts every top cell's particles in ParticleIDs order, whatever order they
  // arrive in (the one-rank order, so the results are the one-rank bits).
  const auto t0 = std::chrono::steady_clock::now();
  const auto tg = domain::top_grid_of(space_.settings(), grid);
  proxies_ = domain::proxy_plan(tg, owner_, rank_, proxies_everywhere_);
  std::int64_t moving = 0;
  // The rows this rank keeps stay where they are until Space::rebuild gathers them, with the
  // arrivals, straight into their cells' order (one pass over every field, not two).
  particles::PendingRows pending;
  {
    const auto copies =
        domain::rebuild_copies(particles_, before, tg, owner_, domain::proxy_ranks(tg, owner_, ranks_, proxies_everywhere_),
                               rank_, ranks_, &moving);
    domain::ExchangeOptions unsorted;
    unsorted.sort_by_id = false;
    unsorted.pending = &pending;
    domain::exchange_copies(particles_, copies, comm_, unsorted);
  }
  migration_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  space_.rebuild(particles_, global, space::Ownership{rank_, owner_, true, proxies_everywhere_}, ti, &pending);
  index_top_cells();
  reset_rows_drift();
  proxies_.proxy_particles = 0;
  for (auto t : space_.top_cells())
    if (!space_.is_local(t)) proxies_.proxy_particles += std::int64_t(space_.cells()[t].size());
  const long long migrated = sum_over_ranks(moving), proxies = sum_over_ranks(proxies_.proxy_particles);
  if (space_.rebuild_count() > 1)
    log("rebuild at step " + std::to_string(state_.step) + ": " + std::to_string(migrated) +
            " particles migrated to their new owners, " + std::to_string(proxies) + " proxies",
        false);
}

void Engine::agree_global_bin() {
  if (comm_ == MPI_COMM_NULL) return;
  int b = global_bin_;
  MPI_Allreduce(MPI_IN_PLACE, &b, 1, MPI_INT, MPI_MIN, comm_);
  if (b == global_bin_) return;
  global_bin_ = b;
  for_each_local_range([&](particles::ParticleStore& store, std::size_t first, std::size_t last) {
    auto* bin = store.data<std::int8_t>(particles::Field::time_bin);
    std::fill(bin + first, bin + last, static_cast<std::int8_t>(b));
  });
}

void Engine::index_top_cells() {
  // The proxies are fresh copies: nothing changed since.
  const auto& cells = space_.cells();
  step_pairs_.clear();  // of the cells before
  top_of_cell_.resize(cells.size());
  for (std::size_t c = 0; c < cells.size(); ++c)
    top_of_cell_[c] = cells[c].parent == space::kNoCell ? space::CellIndex(c) : top_of_cell_[std::size_t(cells[c].parent)];
  changed_cell_.assign(cells.size(), 0);
  if (comm_ != MPI_COMM_NULL) domain::index_proxy_cells(proxies_, space_);
}

void Engine::reset_rows_drift() {
  // Every copy holds its owner's particles here (a rebuild, a restored checkpoint, the first
  // sync): each leaf's particles are at its drift tick.
  const auto& cells = space_.cells();
  rows_drift_.resize(cells.size());
  for (std::size_t c = 0; c < cells.size(); ++c) rows_drift_[c] = cells[c].ti_drift;
}

void Engine::sync_proxies(Sync what) {
  if (comm_ == MPI_COMM_NULL) return;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto leaf : active_leaves_) mark_changed(leaf);
  // Mid-step: the fields the next phase reads, of what changed since the step began; at its
  // end every field of it, which leaves every proxy equal to its owner's particles.
  const std::span<const particles::Field> fields = what == Sync::for_forces    ? std::span(force_sync_fields_)
                                                  : what == Sync::for_wake_up ? std::span(wake_up_sync_fields_)
                                                                              : std::span<const particles::Field>{};
  if (what == Sync::changed || what == Sync::kicked) {
    // The step's end, in one message a link: the states of the leaves that changed, and every
    // field of their particles that changed beyond a drift. The others changed by the drift
    // alone, which each rank makes on its copy as the owner did on its own, from the same
    // tick (rows_drift_): the same arithmetic on the same values, so the same bits.
    std::vector<std::uint8_t> sent(changed_cell_.size());
    for (std::size_t c = 0; c < changed_cell_.size(); ++c) sent[c] = changed_cell_[c] != 0;
    domain::RowSelection rows = changed_rows(true);
    rows.settled = what == Sync::kicked ? kicked_settled_fields_ : settled_fields_;
    // A leaf that was only drifted sends its state alone. Each received leaf is drifted to its
    // state's tick before its marked rows are written, from where this rank's copy is (a
    // mid-step sync of states may have put the cell's tick ahead of its particles), unless
    // this rank drifted it itself this step.
    std::vector<std::uint8_t> drift_here(changed_cell_.size());
    for (std::size_t c = 0; c < changed_cell_.size(); ++c) drift_here[c] = changed_cell_[c] == kDrifted;
    rows.drift_here = drift_here;
    rows.drift = [this](space::CellIndex leaf, IntegerTime ti_drift, bool) {
      auto& tick = rows_drift_[std::size_t(leaf)];
      if (tick != ti_drift) {
        space_.cells()[leaf].ti_drift = tick;  // drift_cell drifts from the cell's tick
        drift_target_ = ti_drift;
        drift_cell(leaf);
      }
      tick = ti_drift;
    };
    exchange_bytes_ += double(domain::sync_proxies(particles_, space_, proxies_, comm_, sent,
                                                   &exchange_wait_seconds_, step_end_fields_, true, &rows));
    // The active proxies' kicks, as their owners gave them: the closing kick over the step that
    // ends (its begin and end are still the old ones here), then the opening kick on the new bin.
    if (what == Sync::kicked)
      for (auto leaf : active_proxies_) {
        kick_cell(space_.cells()[leaf], false, true);
        kick_cell(space_.cells()[leaf], true, true);
      }
  } else {
    // Mid-step, of the fields the next phase reads, the leaves that changed beyond a drift:
    // every proxy leaf a rank reads in that phase it drifted itself, as its owner did (the
    // same drift of the same copy, so the same bits), and the step's end brings the drifts it
    // did not make (the states go for every changed leaf: the bounds and drift ticks).
    // Of those leaves only their active particles changed beyond the drift.
    std::vector<std::uint8_t> changed;
    domain::RowSelection rows;
    const bool by_rows = what == Sync::for_forces || what == Sync::for_wake_up;
    if (by_rows) changed = changed_beyond_drift(), rows = changed_rows(false);
    exchange_bytes_ += double(domain::sync_proxies(
        particles_, space_, proxies_, comm_,
        what == Sync::everything ? std::span<const std::uint8_t>{}
        : changed.empty()        ? std::span<const std::uint8_t>(changed_cell_)
                                 : std::span<const std::uint8_t>(changed),
        &exchange_wait_seconds_, fields, what != Sync::states, by_rows ? &rows : nullptr));
  }
  if (what == Sync::changed || what == Sync::kicked || what == Sync::everything)
    std::fill(changed_cell_.begin(), changed_cell_.end(), 0);
  if (what == Sync::everything) reset_rows_drift();
  exchange_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

domain::RowSelection Engine::changed_rows(bool step_end) {
  mark_rows_changed(step_end);
  domain::RowSelection rows;
  for (int s = 0; s < particles::kSpeciesCount; ++s) rows.whole[s] = rows_changed_[s];
  return rows;
}

void Engine::mark_rows_changed(bool step_end) {
  // A particle changed beyond a drift this step when its step ended now (closing kick, new
  // bin), began now (opening kick) or was cut short by a wake-up (Sph::wake_up moves ti_end
  // before ti_begin + the bin's ticks, which also marks it at every later step end until it
  // is active: more than needed, never less). Nothing else writes an inactive particle: the
  // loops gather into their active particles, the kicks and time-steps pass over the others.
  // Mid-step (before any opening kick or wake-up) that leaves the active particles.
  const IntegerTime ti = ti_force_;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    auto& store = particles_.species[s];
    rows_changed_[s].resize(store.size());
    const bool timed = store.has(particles::Field::ti_begin) && store.has(particles::Field::ti_end) &&
                       store.has(particles::Field::time_bin);
    const auto* begin = timed ? store.data<std::int64_t>(particles::Field::ti_begin) : nullptr;
    const auto* end = timed ? store.data<std::int64_t>(particles::Field::ti_end) : nullptr;
    const auto* bin = timed ? store.data<std::int8_t>(particles::Field::time_bin) : nullptr;
    // Only the leaves a message can carry: those of this rank's top cells that some rank holds
    // as proxies (index_proxy_cells lists each once).
    for (std::size_t t = 0; t < proxies_.leaves.size(); ++t) {
      if (proxies_.leaves[t].empty() || !space_.is_local(space_.top_cells()[t])) continue;
      for (const auto leaf : proxies_.leaves[t]) {
        const std::uint8_t how = changed_cell_[std::size_t(leaf)];
        if (!how) continue;
        const bool changed = (how & kChanged) != 0;  // else only drifted: no row whole
        const auto& cell = space_.cells()[leaf];
        // At the step's end the active ones (their step ended or began now) are marked
        // kSettledRow: their fields of the force phase went mid-step (post_proxy_fields or
        // Sync::for_forces: the leaf was active then too) or were made by the holder's own
        // drift and init tasks (and, after the opening kicks, its replay of the kicks). Woken
        // ones go whole.
        for (std::size_t i = cell.first[s]; i < cell.first[s] + cell.count[s]; ++i) {
          const bool active = !timed || end[i] == ti || (step_end && begin[i] == ti);
          const bool woken = timed && step_end && end[i] - begin[i] != timestep::ticks_of_bin(bin[i]);
          rows_changed_[s][i] = !changed              ? 0
                                : active && step_end ? domain::kSettledRow
                                : active || woken    ? domain::kWholeRow
                                                     : 0;
        }
      }
    }
  }
}

void Engine::exchange_top_cells() {
  if (comm_ == MPI_COMM_NULL) return;
  for (auto& m : modules_) {
    domain::TopCellData* data = m->top_cell_data();
    if (!data) continue;
    const auto t0 = std::chrono::steady_clock::now();
    const auto report = domain::exchange_top_cell_data(*data, space_.owners(), comm_);
    exchange_bytes_ += double(report.bytes_sent);
    exchange_wait_seconds_ += report.waited;
    top_cells_received_ += double(report.cells_received);
    top_cells_summarised_ += double(report.summaries);
    exchange_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
}

std::vector<std::uint8_t> Engine::changed_beyond_drift() const {
  std::vector<std::uint8_t> changed(changed_cell_.size());
  for (std::size_t c = 0; c < changed.size(); ++c) changed[c] = (changed_cell_[c] & kChanged) != 0;
  return changed;
}

void Engine::post_proxy_fields(const std::vector<particles::Field>& fields) {
  const auto t0 = std::chrono::steady_clock::now();
  for (auto leaf : active_leaves_) mark_changed(leaf);
  // Of the leaves that changed beyond a drift only their active particles did (mid-step).
  const auto changed = changed_beyond_drift();
  const domain::RowSelection rows = changed_rows(false);
  exchange_bytes_ += double(fields_in_flight_.post(particles_, space_, proxies_, comm_, changed, fields, &rows));
  exchange_seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<TaskId> Engine::add_proxy_receives() {
  std::vector<TaskId> ready;
  if (!async_fields_ || proxies_.links.empty()) return ready;
  std::vector<TaskId> recv(proxies_.links.size());
  std::vector<std::int32_t> link_of_rank(std::size_t(ranks_), -1);
  for (std::size_t l = 0; l < proxies_.links.size(); ++l) {
    recv[l] = graph_.add_task(recv_type_, -1, -1, std::uint64_t(l), 0);
    link_of_rank[std::size_t(proxies_.links[l].rank)] = std::int32_t(l);
  }
  const auto& cells = space_.cells();
  ready.assign(cells.size(), -1);
  for (auto leaf : space_.leaves()) {
    if (!cells[leaf].foreign || !cells[leaf].size()) continue;
    const auto l = link_of_rank[std::size_t(space_.owner(std::size_t(top_of_cell_[std::size_t(leaf)])))];
    if (l >= 0) ready[std::size_t(leaf)] = recv[std::size_t(l)];
  }
  return ready;
}

void Engine::log_rank_times() {
  if (comm_ == MPI_COMM_NULL) return;
  constexpr int n = 7;
  const double mine[n] = {task_seconds_,          exchange_seconds_,   migration_seconds_,   exchange_bytes_,
                          exchange_wait_seconds_, top_cells_received_, top_cells_summarised_};
  std::vector<double> all(n * std::size_t(ranks_));
  MPI_Gather(mine, n, MPI_DOUBLE, all.data(), n, MPI_DOUBLE, 0, comm_);
  for (int r = 0; r < ranks_ && rank_ == 0; ++r) {
    const double* v = all.data() + n * r;
    char line[400];
    std::snprintf(line, sizeof line,
                  "rank %d: tasks %.3f s (all threads), proxy exchanges %.3f s (%.3f s of it waiting for the "
                  "neighbours' messages; %.1f MB sent), migrations %.3f s, foreign top cells received whole %.0f of %.0f "
                  "summarised",
                  r, v[0], v[1], v[4], v[3] / 1e6, v[2], v[5], v[6]);
    log(line, false);
  }
}

particles::Particles Engine::local_particles(const particles::Particles& p) const {
  particles::Particles out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    std::vector<std::size_t> keep;
    for (auto t : space_.top_cells()) {
      const auto& c = space_.cells()[t];
      if (!space_.is_local(t)) continue;
      for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) keep.push_back(i);
    }
    out.species[s] = p.species[s].subset(keep);
  }
  return out;
}

io::SnapshotLayout Engine::snapshot_layout() const {
  io::TopCellCounts counts;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    counts[s].assign(space_.top_cells().size(), 0);
    for (auto t : space_.top_cells())
      if (space_.is_local(t)) counts[s][std::size_t(t)] = space_.cells()[t].count[s];
  }
  return io::layout_by_top_cell(counts, comm_);
}

}  // namespace banyan::engine
