#include "domain/proxy.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#include "space/space.h"

namespace banyan::domain {

using particles::Field;
using particles::Particles;

namespace {

/// Calls f(c) for each top cell of the pair stencil of top cell (i, j, k), itself included,
/// wrapped when periodic: the cells Space::leaf_pairs pairs it with.
template <class F>
void for_each_stencil(const TopGrid& g, int i, int j, int k, F&& f) {
  const int rx = g.dimension > 0, ry = g.dimension > 1, rz = g.dimension > 2;
  for (int dk = -rz; dk <= rz; ++dk)
    for (int dj = -ry; dj <= ry; ++dj)
      for (int di = -rx; di <= rx; ++di) {
        int n[3] = {i + di, j + dj, k + dk};
        bool outside = false;
        for (int d = 0; d < 3 && !outside; ++d) {
          if (n[d] >= 0 && n[d] < g.dims[d]) continue;
          if (!g.periodic) outside = true;
          else n[d] += n[d] < 0 ? g.dims[d] : -g.dims[d];
        }
        if (!outside) f(std::size_t(n[0]) + std::size_t(g.dims[0]) * (std::size_t(n[1]) + std::size_t(g.dims[1]) * n[2]));
      }
}

/// The part of a cell's state that changes between rebuilds (its tree does not).
struct CellState {
  std::array<double, 3> bbox_lo, bbox_hi, drifted_lo, drifted_hi;
  double h_max, dx_max, v_max, drifted_h_max;
  std::int64_t ti_drift, ti_end_min;
};

CellState state_of(const space::Cell& c) {
  return {c.bbox_lo, c.bbox_hi, c.drifted_lo, c.drifted_hi, c.h_max, c.dx_max, c.v_max, c.drifted_h_max,
          c.ti_drift, c.ti_end_min};
}

void set_state(space::Cell& c, const CellState& s) {
  c.bbox_lo = s.bbox_lo, c.bbox_hi = s.bbox_hi, c.drifted_lo = s.drifted_lo, c.drifted_hi = s.drifted_hi;
  c.h_max = s.h_max, c.dx_max = s.dx_max, c.v_max = s.v_max, c.drifted_h_max = s.drifted_h_max;
  c.ti_drift = s.ti_drift, c.ti_end_min = s.ti_end_min;
}

/// A leaf in a message: its top cell and its place in that top cell's list of leaves.
struct LeafRef {
  std::int32_t top, position;
};

/// The fields sent of each species: `wanted` that the store has, in store order (all: empty).
using FieldLists = std::array<std::vector<Field>, particles::kSpeciesCount>;
FieldLists fields_sent(const Particles& p, std::span<const Field> wanted) {
  FieldLists out;
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    for (Field f : p.species[s].fields())
      if (wanted.empty() || std::find(wanted.begin(), wanted.end(), f) != wanted.end()) out[s].push_back(f);
  return out;
}

/// Refuses marks that do not cover every row of the stores (`what`: who was given them).
void check_marks(const Particles& particles, const RowSelection& rows, const char* what) {
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    if (rows.whole[s].size() < particles.species[s].size())
      throw ExchangeError(std::string(what) + ": " + std::to_string(rows.whole[s].size()) + " row marks for " +
                          std::to_string(particles.species[s].size()) + " rows of PartType" + std::to_string(s));
}

/// Whether field f is one of `rows`' settled fields (not sent for rows marked kSettledRow).
bool is_settled(const RowSelection* rows, Field f) {
  return rows && std::find(rows->settled.begin(), rows->settled.end(), f) != rows->settled.end();
}

/// Bytes of the particles (`fields`; `rows`: with its marks) and, `with_state`, states of
/// `leaves`, in message order.
std::size_t message_bytes(const space::Space& space, const std::vector<space::CellIndex>& leaves,
                          const FieldLists& fields, bool with_state, const RowSelection* rows) {
  // Bytes of a row: of the fields every marked row sends, and of the settled ones.
  std::array<std::size_t, particles::kSpeciesCount> row{}, settled{};
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    for (Field f : fields[s])
      (is_settled(rows, f) ? settled : row)[s] += particles::size_of(particles::info(f).type) * particles::info(f).components;
  std::size_t bytes = 0;
  for (auto l : leaves) {
    const auto& c = space.cells()[l];
    if (with_state) bytes += sizeof(CellState);
    if (rows) {
      bytes += 1;  // the flag: rows follow, or the receiver drifts
      if (!rows->drift_here.empty() && rows->drift_here[std::size_t(l)]) continue;
    }
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      if (c.count[s] == 0) continue;
      if (!rows) {
        bytes += c.count[s] * row[s];
        continue;
      }
      const auto mark = rows->whole[s].subspan(c.first[s], c.count[s]);
      bytes += c.count[s] + std::size_t(std::count_if(mark.begin(), mark.end(), [](std::uint8_t m) { return m != 0; })) * row[s] +
               std::size_t(std::count(mark.begin(), mark.end(), kWholeRow)) * settled[s];
    }
  }
  return bytes;
}

/// Elements `at[0..k)` of `rows` (`elem` bytes each) to consecutive ones of `packed` (pack) or
/// back. The rows are listed once per leaf and species, not tested per field: a test per row
/// and field mispredicts where marked and unmarked rows alternate.
template <class T>
void gather_rows_as(std::byte* rows, std::byte* packed, const std::uint32_t* at, std::size_t k, bool pack) {
  auto* r = reinterpret_cast<T*>(rows);
  auto* p = reinterpret_cast<T*>(packed);
  if (pack)
    for (std::size_t j = 0; j < k; ++j) std::memcpy(p + j, r + at[j], sizeof(T));
  else
    for (std::size_t j = 0; j < k; ++j) std::memcpy(r + at[j], p + j, sizeof(T));
}
void gather_rows(std::byte* rows, std::byte* packed, const std::uint32_t* at, std::size_t k, std::size_t elem,
                 bool pack) {
  switch (elem) {
    case 8: return gather_rows_as<std::uint64_t>(rows, packed, at, k, pack);
    case 4: return gather_rows_as<std::uint32_t>(rows, packed, at, k, pack);
    case 2: return gather_rows_as<std::uint16_t>(rows, packed, at, k, pack);
    case 1: return gather_rows_as<std::uint8_t>(rows, packed, at, k, pack);
  }
  for (std::size_t j = 0; j < k; ++j) {
    if (pack) std::memcpy(packed + j * elem, rows + at[j] * elem, elem);
    else std::memcpy(rows + at[j] * elem, packed + j * elem, elem);
  }
}

/// Packs (pack = true: into `buf`) or unpacks (from `buf`, of `size` bytes) the leaves: per
/// leaf, per species, (`rows`: its rows' marks,) per field, per component, its range of
/// particles (`rows`: its marked rows); then its state (`rows`: first).
/// Returns the bytes.
std::size_t transfer(Particles& p, space::Space& space, const std::vector<space::CellIndex>& leaves, std::byte* buf,
                     std::size_t size, bool pack, const FieldLists& fields, bool with_state, const RowSelection* rows) {
  std::size_t at = 0;
  auto room = [&](std::size_t n) {
    if (at + n > size)
      throw ExchangeError("sync_proxies: a message of " + std::to_string(size) + " bytes is shorter than the leaves it names");
  };
  std::vector<std::uint32_t> marked_at, whole_at;
  auto copy = [&](void* data, std::size_t n) {
    room(n);
    if (pack) std::memcpy(buf + at, data, n);
    else std::memcpy(data, buf + at, n);
    at += n;
  };
  for (auto l : leaves) {
    space::Cell& leaf = space.cells()[l];
    // With marks the state comes first, then whether rows follow: the receiver's drift to the
    // state's tick precedes the rows.
    CellState st{};
    bool rows_follow = true;
    if (rows) {
      if (pack) st = state_of(leaf);
      if (with_state) copy(&st, sizeof st);
      std::uint8_t flag = rows->drift_here.empty() || !rows->drift_here[std::size_t(l)];
      copy(&flag, 1);
      rows_follow = flag != 0;
      if (!pack && rows->drift) rows->drift(l, st.ti_drift, rows_follow);
    }
    for (int s = 0; s < particles::kSpeciesCount && rows_follow; ++s) {
      auto& store = p.species[s];
      const std::size_t n = leaf.count[s];
      if (n == 0) continue;
      // The marks travel first: the receiver reads them in place.
      const std::uint8_t* mark = nullptr;
      if (rows) {
        room(n);
        if (pack) std::memcpy(buf + at, rows->whole[s].data() + leaf.first[s], n);
        mark = reinterpret_cast<const std::uint8_t*>(buf + at);
        at += n;
      }
      // The marked rows (leaf-relative), and of them those marked kWholeRow, listed once.
      marked_at.clear();
      whole_at.clear();
      for (std::size_t i = 0; mark && i < n; ++i) {
        if (mark[i]) marked_at.push_back(std::uint32_t(i));
        if (mark[i] == kWholeRow) whole_at.push_back(std::uint32_t(i));
      }
      for (Field f : fields[s]) {
        const auto& fi = particles::info(f);
        const std::size_t elem = particles::size_of(fi.type);
        std::byte* base = store.bytes(f).data();
        const bool settled = is_settled(rows, f);  // of the rows marked kWholeRow only
        const auto& at_rows = settled ? whole_at : marked_at;
        for (int comp = 0; comp < fi.components; ++comp) {
          std::byte* first = base + (std::size_t(comp) * store.size() + leaf.first[s]) * elem;
          if (!mark || at_rows.size() == n) {
            copy(first, n * elem);
            continue;
          }
          room(at_rows.size() * elem);
          gather_rows(first, buf + at, at_rows.data(), at_rows.size(), elem, pack);
          at += at_rows.size() * elem;
        }
      }
    }
    if (!with_state) continue;
    if (!rows) {
      st = state_of(leaf);
      copy(&st, sizeof st);
    }
    if (!pack) set_state(leaf, st);
  }
  return at;
}

}  // namespace

ProxyPlan proxy_plan(const TopGrid& grid, std::span<const std::int32_t> owner, int rank, bool every_cell) {
  if (owner.size() != grid.cells())
    throw ExchangeError("proxy_plan: " + std::to_string(owner.size()) + " owners for " +
                        std::to_string(grid.cells()) + " top cells");
  int ranks = rank + 1;
  for (auto o : owner) ranks = std::max(ranks, o + 1);
  std::vector<std::vector<std::int32_t>> send(ranks), recv(ranks);
  if (every_cell) {
    for (std::size_t c = 0; c < owner.size(); ++c)
      for (int r = 0; r < ranks; ++r) {
        if (owner[c] == rank && r != rank) send[r].push_back(std::int32_t(c));
        if (owner[c] == r && r != rank) recv[r].push_back(std::int32_t(c));
      }
  }
  for (int k = 0; k < grid.dims[2] && !every_cell; ++k)
    for (int j = 0; j < grid.dims[1]; ++j)
      for (int i = 0; i < grid.dims[0]; ++i) {
        const std::size_t c = std::size_t(i) + std::size_t(grid.dims[0]) * (std::size_t(j) + std::size_t(grid.dims[1]) * k);
        const int oc = owner[c];
        for_each_stencil(grid, i, j, k, [&](std::size_t n) {
          const int on = owner[n];
          if (oc == on) return;
          // c and its neighbour n on different ranks: the owner of c sends it to the owner of n.
          if (oc == rank) send[on].push_back(std::int32_t(c));
          if (on == rank) recv[oc].push_back(std::int32_t(c));
        });
      }
  ProxyPlan plan;
  for (int r = 0; r < ranks; ++r) {
    for (auto* v : {&send[r], &recv[r]}) {
      std::sort(v->begin(), v->end());
      v->erase(std::unique(v->begin(), v->end()), v->end());
    }
    if (!send[r].empty() || !recv[r].empty()) plan.links.push_back({r, std::move(send[r]), std::move(recv[r])});
  }
  return plan;
}

ProxyRanks proxy_ranks(const TopGrid& grid, std::span<const std::int32_t> owner, int ranks, bool every_cell) {
  if (owner.size() != grid.cells())
    throw ExchangeError("proxy_ranks: " + std::to_string(owner.size()) + " owners for " +
                        std::to_string(grid.cells()) + " top cells");
  ProxyRanks out;
  out.first.assign(grid.cells() + 1, 0);
  std::vector<std::int32_t> here;
  for (int k = 0; k < grid.dims[2]; ++k)
    for (int j = 0; j < grid.dims[1]; ++j)
      for (int i = 0; i < grid.dims[0]; ++i) {
        const std::size_t c = std::size_t(i) + std::size_t(grid.dims[0]) * (std::size_t(j) + std::size_t(grid.dims[1]) * k);
        here.clear();
        if (every_cell) {
          for (int r = 0; r < ranks; ++r)
            if (r != owner[c]) here.push_back(r);
        } else {
          // As proxy_plan: c goes to the owner of each stencil neighbour on another rank.
          for_each_stencil(grid, i, j, k, [&](std::size_t n) {
            if (owner[n] != owner[c]) here.push_back(owner[n]);
          });
          std::sort(here.begin(), here.end());
          here.erase(std::unique(here.begin(), here.end()), here.end());
        }
        out.rank.insert(out.rank.end(), here.begin(), here.end());
        out.first[c + 1] = out.rank.size();
      }
  return out;
}

Copies rebuild_copies(const Particles& local, const HeldBefore& before, const TopGrid& grid,
                      std::span<const std::int32_t> owner, const ProxyRanks& proxies, int rank, int ranks,
                      std::int64_t* migrating) {
  if (owner.size() != grid.cells() || proxies.first.size() != grid.cells() + 1)
    throw ExchangeError("rebuild_copies: " + std::to_string(owner.size()) + " owners and " +
                        std::to_string(proxies.first.size()) + " proxy offsets for " + std::to_string(grid.cells()) +
                        " top cells");
  const bool keeping = !before.owner.empty();
  if (keeping && before.holders.first.size() != before.owner.size() + 1)
    throw ExchangeError("rebuild_copies: " + std::to_string(before.holders.first.size()) + " holder offsets for " +
                        std::to_string(before.owner.size()) + " top cells of before");
  auto has = [](std::span<const std::int32_t> set, int r) { return std::binary_search(set.begin(), set.end(), r); };
  auto old_top = [&](std::int32_t t) {
    if (t < 0 || std::size_t(t) >= before.owner.size())
      throw ExchangeError("rebuild_copies: rows in top cell " + std::to_string(t) + " of " +
                          std::to_string(before.owner.size()));
    return std::size_t(t);
  };
  Copies out;
  if (keeping) out.not_sent.assign(std::size_t(ranks), 0), out.kept_from.assign(std::size_t(ranks), 0);
  std::int64_t moving = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = local.species[s];
    if (store.empty()) continue;
    const double* x[3] = {store.data<double>(Field::coordinates, 0), store.data<double>(Field::coordinates, 1),
                          store.data<double>(Field::coordinates, 2)};
    auto& index = out.index[s];
    auto& dest = out.rank[s];
    for (const auto& rows : before.own[s]) {
      // Ranks that held the particle's top cell of before as a proxy (none when not keeping).
      const std::span<const std::int32_t> held =
          keeping ? before.holders.of(old_top(rows.top)) : std::span<const std::int32_t>{};
      for (std::size_t i = rows.first; i < rows.last; ++i) {
        const std::size_t c = grid.cell_of({x[0][i], x[1][i], x[2][i]});
        index.push_back(i), dest.push_back(owner[c]);
        moving += owner[c] != rank;
        for (auto r : proxies.of(c)) {
          if (r != rank && has(held, r)) {
            ++out.not_sent[std::size_t(r)];  // r keeps its copy
            continue;
          }
          index.push_back(i), dest.push_back(r);
        }
      }
    }
    if (!keeping) continue;
    for (const auto& rows : before.proxies[s]) {
      const std::size_t t = old_top(rows.top);
      for (std::size_t i = rows.first; i < rows.last; ++i) {
        const std::size_t c = grid.cell_of({x[0][i], x[1][i], x[2][i]});
        if (!has(proxies.of(c), rank)) continue;  // no longer a proxy here (or now this rank's own)
        index.push_back(i), dest.push_back(rank);
        ++out.kept_from[std::size_t(before.owner[t])];
      }
    }
  }
  if (migrating) *migrating = moving;
  return out;
}

void index_proxy_cells(ProxyPlan& plan, const space::Space& space) {
  plan.leaves.assign(space.top_cells().size(), {});
  for (const auto& link : plan.links)
    for (const auto* list : {&link.send, &link.recv})
      for (auto t : *list) {
        auto& leaves = plan.leaves[std::size_t(t)];
        if (!leaves.empty()) continue;
        for (auto c : space.subtree(t))
          if (space.cells()[c].is_leaf()) leaves.push_back(c);
      }
}

namespace {
constexpr int kTagSync = 0x5052, kTagFields = 0x5046;  // "PR", "PF"

/// The message to `link`'s rank: the number of leaves, their references, then their particles
/// (`fields`) and, `with_state`, their states.
MessageBuffer build_message(Particles& particles, space::Space& space, const ProxyPlan& plan,
                            const ProxyPlan::Link& link, std::span<const std::uint8_t> changed,
                            const FieldLists& fields, bool with_state, const RowSelection* rows = nullptr) {
  std::vector<LeafRef> refs;
  std::vector<space::CellIndex> leaves;
  for (auto t : link.send) {
    const auto& list = plan.leaves[std::size_t(t)];
    for (std::size_t k = 0; k < list.size(); ++k)
      if (changed.empty() || changed[std::size_t(list[k])]) {
        refs.push_back({t, std::int32_t(k)});
        leaves.push_back(list[k]);
      }
  }
  const std::size_t head = sizeof(std::int32_t) + sizeof(LeafRef) * refs.size();
  MessageBuffer out(head + message_bytes(space, leaves, fields, with_state, rows));
  const auto n = std::int32_t(refs.size());
  std::memcpy(out.data(), &n, sizeof n);
  if (n) std::memcpy(out.data() + sizeof n, refs.data(), sizeof(LeafRef) * refs.size());
  transfer(particles, space, leaves, out.data() + head, out.size() - head, true, fields, with_state, rows);
  return out;
}

/// Unpacks a message of `link`'s rank (build_message's) into the proxies.
void read_message(Particles& particles, space::Space& space, const ProxyPlan& plan, const ProxyPlan::Link& link,
                  const MessageBuffer& in, const FieldLists& fields, bool with_state, const RowSelection* rows = nullptr) {
  std::int32_t n = 0;
  if (in.size() < sizeof n) throw ExchangeError("sync_proxies: an empty message from rank " + std::to_string(link.rank));
  std::memcpy(&n, in.data(), sizeof n);
  std::vector<LeafRef> refs(std::size_t(std::max(n, 0)));
  if (in.size() < sizeof n + sizeof(LeafRef) * refs.size())
    throw ExchangeError("sync_proxies: a truncated message from rank " + std::to_string(link.rank));
  if (n) std::memcpy(refs.data(), in.data() + sizeof n, sizeof(LeafRef) * refs.size());
  // Every leaf must be of a top cell this rank holds a proxy of, from that rank (the trees of
  // both sides are the same): else the message would be misread.
  std::vector<space::CellIndex> leaves;
  leaves.reserve(refs.size());
  for (const auto& r : refs) {
    if (!std::binary_search(link.recv.begin(), link.recv.end(), r.top) || r.position < 0 ||
        std::size_t(r.position) >= plan.leaves[std::size_t(r.top)].size())
      throw ExchangeError("sync_proxies: rank " + std::to_string(link.rank) + " sent leaf " + std::to_string(r.position) +
                          " of top cell " + std::to_string(r.top) + ", which is not one of its proxies here");
    leaves.push_back(plan.leaves[std::size_t(r.top)][std::size_t(r.position)]);
  }
  const std::size_t head = sizeof(std::int32_t) + sizeof(LeafRef) * refs.size();
  // Without marks the size follows from the leaves (checked before anything is written); with
  // them, the unpacking stops at the message's end, and nothing may be left over.
  const auto misfit = [&] {
    return ExchangeError("sync_proxies: " + std::to_string(in.size()) + " bytes from rank " + std::to_string(link.rank) +
                         " do not fit the leaves they name here");
  };
  if (!rows && head + message_bytes(space, leaves, fields, with_state, nullptr) != in.size()) throw misfit();
  if (head + transfer(particles, space, leaves, const_cast<std::byte*>(in.data()) + head, in.size() - head, false,
                      fields, with_state, rows) != in.size())
    throw misfit();
}

}  // namespace

std::size_t sync_proxies(Particles& particles, space::Space& space, const ProxyPlan& plan, MPI_Comm comm,
                         std::span<const std::uint8_t> changed, double* waited, std::span<const Field> wanted,
                         bool with_particles, const RowSelection* rows) {
  if (plan.links.empty()) return 0;
  if (rows && !with_particles) rows = nullptr;
  if (rows) check_marks(particles, *rows, "sync_proxies");
  const FieldLists fields = with_particles ? fields_sent(particles, wanted) : FieldLists{};
  std::vector<MessageBuffer> out(plan.links.size());
  std::vector<MPI_Request> requests;
  std::size_t sent = 0;
  for (std::size_t l = 0; l < plan.links.size(); ++l) {
    out[l] = build_message(particles, space, plan, plan.links[l], changed, fields, true, rows);
    send_in_pieces(out[l].data(), out[l].size(), plan.links[l].rank, kTagSync, comm, requests);
    sent += out[l].size();
  }
  for (const auto& link : plan.links)
    read_message(particles, space, plan, link, receive_in_pieces(link.rank, kTagSync, comm, waited), fields, true, rows);
  MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
  return sent;
}

std::size_t ProxyFieldsInFlight::post(Particles& particles, space::Space& space, const ProxyPlan& plan,
                                      MPI_Comm comm, std::span<const std::uint8_t> changed,
                                      std::span<const Field> wanted, const RowSelection* rows) {
  complete();
  plan_ = &plan;
  comm_ = comm;
  wanted_.assign(wanted.begin(), wanted.end());
  by_rows_ = rows != nullptr;
  if (rows) check_marks(particles, *rows, "proxy fields");
  // The receiving side reads the marks from the message but has no settled list.
  if (rows && !rows->settled.empty())
    throw ExchangeError("proxy fields: settled fields are for sync_proxies, whose both sides pass them");
  buffers_.clear();
  buffers_.resize(plan.links.size());
  requests_.clear();
  received_.assign(plan.links.size(), 0);
  const FieldLists fields = fields_sent(particles, wanted);
  std::size_t sent = 0;
  for (std::size_t l = 0; l < plan.links.size(); ++l) {
    buffers_[l] = build_message(particles, space, plan, plan.links[l], changed, fields, false, rows);
    send_in_pieces(buffers_[l].data(), buffers_[l].size(), plan.links[l].rank, kTagFields, comm, requests_);
    sent += buffers_[l].size();
  }
  return sent;
}

bool ProxyFieldsInFlight::try_receive(Particles& particles, space::Space& space, std::size_t link) {
  if (received_.at(link)) return true;
  int flag = 0;
  MPI_Status status;
  MPI_Iprobe(plan_->links[link].rank, kTagFields, comm_, &flag, &status);
  if (!flag) return false;
  const auto in = receive_in_pieces(plan_->links[link].rank, kTagFields, comm_);
  RowSelection rows;
  read_message(particles, space, *plan_, plan_->links[link], in, fields_sent(particles, wanted_), false,
               by_rows_ ? &rows : nullptr);
  received_[link] = 1;
  return true;
}

void ProxyFieldsInFlight::complete() {
  if (!requests_.empty()) MPI_Waitall(int(requests_.size()), requests_.data(), MPI_STATUSES_IGNORE);
  requests_.clear();
  buffers_.clear();
}

}  // namespace banyan::domain
