#include "domain/cell_packets.h"

#include "base/byte_io.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>
#include <string>

#include "domain/exchange.h"

namespace banyan::domain {

using particles::Field;

std::vector<std::byte> particle_bytes(const particles::Particles& p,
                                      const std::array<std::size_t, particles::kSpeciesCount>& first,
                                      const std::array<std::uint64_t, particles::kSpeciesCount>& count) {
  std::vector<std::byte> out;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = p.species[s];
    if (count[s] == 0) continue;
    for (Field f : store.fields()) {
      const auto& fi = particles::info(f);
      const std::size_t elem = particles::size_of(fi.type);
      const std::byte* base = store.bytes(f).data();
      for (int c = 0; c < fi.components; ++c) {
        const std::byte* from = base + (std::size_t(c) * store.size() + first[s]) * elem;
        out.insert(out.end(), from, from + count[s] * elem);
      }
    }
  }
  return out;
}

void place_particles(particles::Particles& p, const std::vector<CellPacket>& packets) {
  std::array<std::size_t, particles::kSpeciesCount> row{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    if (!p.species[s].empty()) throw std::logic_error("place_particles: the stores must be empty");
    std::size_t n = 0;
    for (const auto& k : packets) n += k.count[s];
    p.species[s].resize_for_overwrite(n);
  }
  for (const auto& k : packets) {
    std::size_t at = 0;
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      auto& store = p.species[s];
      if (k.count[s] == 0) continue;
      if (k.particles.size() - at < k.count[s] * store.bytes_per_particle())
        throw std::runtime_error("a cell's particles do not fit their message");
      for (Field f : store.fields()) {
        const auto& fi = particles::info(f);
        const std::size_t elem = particles::size_of(fi.type);
        std::byte* base = store.bytes(f).data();
        for (int c = 0; c < fi.components; ++c) {
          std::memcpy(base + (std::size_t(c) * store.size() + row[s]) * elem, k.particles.data() + at, k.count[s] * elem);
          at += k.count[s] * elem;
        }
      }
      row[s] += k.count[s];
    }
    if (at != k.particles.size()) throw std::runtime_error("a cell's message has bytes beyond its particles");
  }
}


std::vector<CellPacket> route_packets(const std::vector<CellPacket>& mine,
                                      const std::vector<std::vector<std::int32_t>>& recipients, MPI_Comm comm,
                                      std::int64_t max_bytes_per_message) {
  int size = 1;
  MPI_Comm_size(comm, &size);
  std::vector<std::vector<std::byte>> to(static_cast<std::size_t>(size));
  for (const auto& p : mine) {
    if (p.top < 0 || std::size_t(p.top) >= recipients.size())
      throw ExchangeError("route_packets: top cell " + std::to_string(p.top) + " outside the grid");
    for (auto r : recipients[std::size_t(p.top)]) {
      if (r < 0 || r >= size)
        throw ExchangeError("route_packets: top cell " + std::to_string(p.top) + " is for rank " + std::to_string(r) +
                            ", not a rank of " + std::to_string(size));
      auto& out = to[std::size_t(r)];
      put_bytes(out, p.top);
      for (auto c : p.count) put_bytes(out, c);
      put_bytes(out, std::uint64_t(p.tree.size()));
      put_bytes(out, std::uint64_t(p.particles.size()));
      out.insert(out.end(), p.tree.begin(), p.tree.end());
      out.insert(out.end(), p.particles.begin(), p.particles.end());
    }
  }
  // In rounds (exchange_bytes): a checkpoint of a large run sends each rank more than the 2^31
  // bytes one MPI call's int counts hold.
  std::vector<std::vector<std::byte>> received = exchange_bytes(to, comm, max_bytes_per_message);
  to.clear();
  std::vector<CellPacket> out;
  constexpr const char* kWhat = "a cell message";
  for (auto& stream : received) {
    for (std::span<const std::byte> in(stream); !in.empty();) {
      CellPacket p;
      p.top = take_bytes<std::int32_t>(in, kWhat);
      for (auto& c : p.count) c = take_bytes<std::uint64_t>(in, kWhat);
      const auto tree_bytes = take_bytes<std::uint64_t>(in, kWhat);
      const auto particle_bytes_n = take_bytes<std::uint64_t>(in, kWhat);
      if (in.size() < tree_bytes + particle_bytes_n) throw std::runtime_error("a cell message is truncated");
      p.tree.assign(in.begin(), in.begin() + std::ptrdiff_t(tree_bytes));
      in = in.subspan(tree_bytes);
      p.particles.assign(in.begin(), in.begin() + std::ptrdiff_t(particle_bytes_n));
      in = in.subspan(particle_bytes_n);
      out.push_back(std::move(p));
    }
    std::vector<std::byte>().swap(stream);  // each source's bytes go once unpacked
  }
  std::sort(out.begin(), out.end(), [](const CellPacket& a, const CellPacket& b) { return a.top < b.top; });
  return out;
}

}  // namespace banyan::domain
