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

/// Bytes of the particles and cell states of `tops`, in message order.
std::size_t message_bytes(const Particles& p, const space::Space& space, const std::vector<std::int32_t>& tops) {
  std::size_t bytes = 0;
  for (auto t : tops) {
    const auto& c = space.cells()[t];
    for (int s = 0; s < particles::kSpeciesCount; ++s)
      bytes += c.count[s] * p.species[s].bytes_per_particle();
    bytes += space.subtree(t).size() * sizeof(CellState);
  }
  return bytes;
}

/// Packs (to = true: into `buf`) or unpacks (from `buf`) the cells `tops`: per top cell, per
/// species, per field, per component, the cell's range of particles; then its tree's states.
void transfer(Particles& p, space::Space& space, const std::vector<std::int32_t>& tops, std::byte* buf,
              bool pack) {
  std::size_t at = 0;
  auto copy = [&](void* data, std::size_t n) {
    if (pack) std::memcpy(buf + at, data, n);
    else std::memcpy(data, buf + at, n);
    at += n;
  };
  for (auto t : tops) {
    const space::Cell& top = space.cells()[t];
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      auto& store = p.species[s];
      if (top.count[s] == 0) continue;
      for (Field f : store.fields()) {
        const auto& fi = particles::info(f);
        const std::size_t elem = particles::size_of(fi.type);
        std::byte* base = store.bytes(f).data();
        for (int comp = 0; comp < fi.components; ++comp)
          copy(base + (std::size_t(comp) * store.size() + top.first[s]) * elem, top.count[s] * elem);
      }
    }
    for (auto c : space.subtree(t)) {
      CellState st = state_of(space.cells()[c]);
      copy(&st, sizeof st);
      if (!pack) set_state(space.cells()[c], st);
    }
  }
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

std::int64_t fetch_proxies(Particles& local, const TopGrid& grid, const ProxyPlan& plan, MPI_Comm comm) {
  // The ranks each top cell goes to.
  std::vector<std::vector<std::int32_t>> to(grid.cells());
  for (const auto& link : plan.links)
    for (auto c : link.send) to[std::size_t(c)].push_back(link.rank);
  Particles copies = local;
  Destinations dest;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = local.species[s];
    std::vector<std::size_t> picked;
    if (!store.empty()) {
      const double* x[3] = {store.data<double>(Field::coordinates, 0), store.data<double>(Field::coordinates, 1),
                            store.data<double>(Field::coordinates, 2)};
      for (std::size_t i = 0; i < store.size(); ++i)
        for (auto r : to[grid.cell_of({x[0][i], x[1][i], x[2][i]})]) {
          picked.push_back(i);
          dest.rank[s].push_back(r);
        }
    }
    copies.species[s].select(picked);
  }
  exchange_particles(copies, dest, comm);
  std::int64_t received = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    local.species[s].append(copies.species[s]);
    received += std::int64_t(copies.species[s].size());
  }
  return received;
}

std::size_t sync_proxies(Particles& particles, space::Space& space, const ProxyPlan& plan, MPI_Comm comm,
                         std::span<const std::uint8_t> changed) {
  if (plan.links.empty()) return 0;
  constexpr int kTag = 0x5052;  // "PR"
  std::vector<std::vector<std::byte>> out(plan.links.size());
  std::vector<MPI_Request> requests(plan.links.size());
  std::size_t sent = 0;
  for (std::size_t l = 0; l < plan.links.size(); ++l) {
    const auto& link = plan.links[l];
    // The message: the number of cells, their indices, then their particles and trees.
    std::vector<std::int32_t> tops;
    for (auto t : link.send)
      if (changed.empty() || changed[std::size_t(t)]) tops.push_back(t);
    const std::size_t head = sizeof(std::int32_t) * (1 + tops.size());
    out[l].resize(head + message_bytes(particles, space, tops));
    const auto n = std::int32_t(tops.size());
    std::memcpy(out[l].data(), &n, sizeof n);
    if (n) std::memcpy(out[l].data() + sizeof n, tops.data(), sizeof(std::int32_t) * tops.size());
    transfer(particles, space, tops, out[l].data() + head, true);
    if (out[l].size() > std::size_t(INT32_MAX))
      throw ExchangeError("sync_proxies: " + std::to_string(out[l].size()) + " bytes to rank " +
                          std::to_string(link.rank) + " exceed one MPI message");
    MPI_Isend(out[l].data(), int(out[l].size()), MPI_BYTE, link.rank, kTag, comm, &requests[l]);
    sent += out[l].size();
  }
  std::vector<std::byte> in;
  for (const auto& link : plan.links) {
    MPI_Status status;
    MPI_Probe(link.rank, kTag, comm, &status);
    int bytes = 0;
    MPI_Get_count(&status, MPI_BYTE, &bytes);
    in.resize(std::size_t(bytes));
    MPI_Recv(in.data(), bytes, MPI_BYTE, link.rank, kTag, comm, MPI_STATUS_IGNORE);
    std::int32_t n = 0;
    std::memcpy(&n, in.data(), sizeof n);
    std::vector<std::int32_t> tops(std::size_t(std::max(n, 0)));
    if (n) std::memcpy(tops.data(), in.data() + sizeof n, sizeof(std::int32_t) * tops.size());
    // Every cell must be one this rank holds a proxy of, from that rank, with the sender's
    // particle counts (the trees of both sides are the same): else the message would be
    // misread.
    for (auto t : tops)
      if (!std::binary_search(link.recv.begin(), link.recv.end(), t))
        throw ExchangeError("sync_proxies: rank " + std::to_string(link.rank) + " sent top cell " +
                            std::to_string(t) + ", which is not one of its proxies here");
    const std::size_t head = sizeof(std::int32_t) * (1 + tops.size());
    if (head + message_bytes(particles, space, tops) != in.size())
      throw ExchangeError("sync_proxies: " + std::to_string(in.size()) + " bytes from rank " +
                          std::to_string(link.rank) + " do not fit the trees of its cells here");
    transfer(particles, space, tops, in.data() + head, false);
  }
  MPI_Waitall(int(requests.size()), requests.data(), MPI_STATUSES_IGNORE);
  return sent;
}

}  // namespace banyan::domain
