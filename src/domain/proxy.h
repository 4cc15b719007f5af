// Proxies (SWIFT's foreign cells): each rank holds, beside its own particles, copies of the
// particles of the foreign top cells in the pair stencil of its own ones, so that its pair tasks
// read them exactly as they read local cells. The copies come whole at a rebuild where a rank
// did not hold them as proxies before (in the rebuild's one exchange with the migrating
// particles: rebuild_copies; the others stay where they are) and are kept equal to
// their owner's particles and cell state by sync_proxies(): the engine calls it where a phase of
// the step changed what the next phase reads across cells (engine_domain.cpp says which, and why each is needed).
//
// What each rank sends and receives is a function of the owners alone (proxy_plan), so the two
// sides of every link agree on the message sizes without a message about them.
#pragma once

#include <mpi.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "domain/exchange.h"
#include "domain/messages.h"
#include "particles/particle_store.h"

namespace banyan::space {
class Space;
}

namespace banyan::domain {

/// The top cells this rank exchanges with each other rank.
struct ProxyPlan {
  struct Link {
    int rank = 0;
    /// This rank's top cells in the pair stencil of a top cell of `rank` (increasing).
    std::vector<std::int32_t> send;
    /// `rank`'s top cells in the pair stencil of a top cell of this rank (increasing): this
    /// rank's proxies from `rank`, which sends exactly these.
    std::vector<std::int32_t> recv;
  };
  std::vector<Link> links;  ///< by increasing rank; only ranks with something to exchange
  /// Particles this rank holds as proxies since the last rebuild.
  std::int64_t proxy_particles = 0;
  /// Per top cell sent or received: its leaves in Space::subtree order (index_proxy_cells),
  /// which both sides of a link share (the same tree): a message names a leaf by its top cell
  /// and its place in this list.
  std::vector<std::vector<std::int32_t>> leaves;
};

/// Fills plan.leaves from the space built with the plan's proxies (after each rebuild). Local.
void index_proxy_cells(ProxyPlan& plan, const space::Space& space);

/// The plan of `rank` for a grid and its owners (one entry per top cell). Local. With
/// `every_cell` (a module reads every cell each step: the gravity tree), every top cell goes
/// to every rank: each rank then holds a copy of every particle (memory and messages O(N) per
/// rank: the exchange of multipoles and of the opened subtrees only is not written yet).
ProxyPlan proxy_plan(const TopGrid& grid, std::span<const std::int32_t> owner, int rank, bool every_cell = false);

/// The ranks that hold each top cell as a proxy: every rank other than the cell's owner that
/// owns a cell of its pair stencil (all ranks but the owner with `every_cell`). Local; the same
/// sets proxy_plan gives each rank in its links' `recv`.
struct ProxyRanks {
  std::vector<std::size_t> first;  ///< cell c's ranks are rank[first[c], first[c + 1]), increasing
  std::vector<std::int32_t> rank;
  std::span<const std::int32_t> of(std::size_t c) const { return {rank.data() + first[c], first[c + 1] - first[c]}; }
};
ProxyRanks proxy_ranks(const TopGrid& grid, std::span<const std::int32_t> owner, int ranks, bool every_cell = false);

/// What a rank holds before a rebuild, by top cell of the grid of before.
struct HeldBefore {
  struct Rows {
    std::size_t first = 0, last = 0;  ///< rows [first, last) of the store
    std::int32_t top = -1;            ///< their top cell (grid of before)
  };
  /// Per species: the rows this rank owns, and those it holds as proxies.
  std::array<std::vector<Rows>, particles::kSpeciesCount> own, proxies;
  /// The owners of before, per top cell (empty: nothing was built; no proxy is kept).
  std::vector<std::int32_t> owner;
  /// Who held each top cell of before as a proxy (proxy_ranks of the grid and owners of before).
  ProxyRanks holders;
};

/// A rebuild's particle moves as one exchange (exchange_copies): each particle this rank owns
/// goes to the owner of its top cell in `grid` and, as a proxy, to the ranks of `proxies` for
/// that cell (this rank included: it keeps a copy); afterwards every rank holds the particles
/// of its top cells and a copy of every particle of its proxy cells. A proxy that stays a proxy
/// of the rank holding it (it held the particle's top cell of before as a proxy, and holds its
/// new one so) is kept there and not sent again: sync_proxies keeps every proxy equal to its
/// owner's particle at each step's end, and both sides drift it alike before a rebuild, so
/// owner and holder see the same position and agree (Copies::not_sent and kept_from, checked
/// by exchange_copies). The other proxies are dropped; a particle whose new owner held it as
/// a proxy comes fresh from its old owner. `migrating` (when given) gets the number of
/// particles whose owner changes. Local.
Copies rebuild_copies(const particles::Particles& local, const HeldBefore& before, const TopGrid& grid,
                      std::span<const std::int32_t> owner, const ProxyRanks& proxies, int rank, int ranks,
                      std::int64_t* migrating = nullptr);

/// Copies every field of the particles of each leaf of the sent top cells whose `changed` byte
/// (per cell index) is set (every leaf when `changed` is empty), and the leaf's state (bounds,
/// drift tick, earliest step end, speed, smoothing lengths), over its proxy: one message per
/// linked rank (non-blocking sends; each message lists its leaves, the receiver sizes it with
/// MPI_Probe). The parents' bounds follow from their leaves (Space::bounds_at). The space must
/// have been built with the proxies of `plan` (Space::rebuild with Ownership::proxies) and
/// index_proxy_cells called: sender and receiver then hold the same tree for every cell.
/// `fields`: only these (of those the stores have; empty: every field). Returns the bytes this
/// rank sent; adds to `waited` (when given) the seconds spent waiting for the linked ranks'
/// messages to arrive (MPI_Probe).
/// `with_particles` false: the leaves' states alone.
/// `rows` (when given): of the sent leaves, every field (of `fields`) of the rows it marks whole,
/// every field but its settled ones of the rows it marks kSettledRow, and nothing of the others;
/// each message carries its leaves' marks.
/// A leaf its sender flags `drift_here` sends no rows at all: it changed by a drift alone, which
/// the receiver makes itself where it has not (`drift`: the same arithmetic on the same copy
/// gives the owner's bits).
/// RowSelection's marks: a row sent whole, a row sent without the settled fields, a row not sent.
inline constexpr std::uint8_t kWholeRow = 1, kSettledRow = 2;
struct RowSelection {
  /// Per species, one byte per store row (read for the sent leaves only): kWholeRow where every
  /// field goes, kSettledRow where every field but `settled` goes, 0 where nothing does.
  std::array<std::span<const std::uint8_t>, particles::kSpeciesCount> whole;
  /// The fields a row marked kSettledRow does not send: the receiver holds them already (the
  /// step end's active particles, whose fields of the force phase went mid-step and which
  /// nothing wrote since) or makes them itself (the engine's replay of their kicks).
  std::span<const particles::Field> settled;
  /// Per cell index (sender): 1 for a leaf that changed by a drift alone (empty: none).
  std::span<const std::uint8_t> drift_here;
  /// Receiver: called for each leaf received, before its rows are written, with the drift tick
  /// of its owner's state and whether its rows follow (false: a drift_here leaf). May be empty.
  std::function<void(std::int32_t leaf, std::int64_t ti_drift, bool rows_follow)> drift;
};
std::size_t sync_proxies(particles::Particles& particles, space::Space& space, const ProxyPlan& plan,
                         MPI_Comm comm, std::span<const std::uint8_t> changed = {}, double* waited = nullptr,
                         std::span<const particles::Field> fields = {}, bool with_particles = true,
                         const RowSelection* rows = nullptr);

/// The particle fields of the changed leaves sent to the linked ranks without waiting (their
/// states went before, by sync_proxies without particles): each rank's tasks go on, and a
/// receive task of the graph (try_receive, from the scheduler's poll) takes each link's
/// message when it is there, before the tasks that read those proxies.
class ProxyFieldsInFlight {
 public:
  ~ProxyFieldsInFlight() { complete(); }
  /// Packs and posts (MPI_Isend) the messages; returns the bytes. Completes earlier ones first.
  /// `rows` (when given; its `drift` is not used): only its marked rows (no settled fields).
  std::size_t post(particles::Particles& particles, space::Space& space, const ProxyPlan& plan, MPI_Comm comm,
                   std::span<const std::uint8_t> changed, std::span<const particles::Field> fields,
                   const RowSelection* rows = nullptr);
  /// Link `link`'s message received and unpacked (MPI_Iprobe: false while it has not come).
  bool try_receive(particles::Particles& particles, space::Space& space, std::size_t link);
  /// Waits for this rank's sends to complete (their buffers are then free).
  void complete();

 private:
  const ProxyPlan* plan_ = nullptr;
  MPI_Comm comm_ = MPI_COMM_NULL;
  std::vector<particles::Field> wanted_;
  bool by_rows_ = false;                   ///< posted with a RowSelection
  std::vector<MessageBuffer> buffers_;
  std::vector<MPI_Request> requests_;
  std::vector<std::uint8_t> received_;
};

}  // namespace banyan::domain
