// Whole top cells as messages: a cell's tree (Space::tree_of) and its particles, every field.
// What a checkpoint written by several ranks holds per top cell, and how a restart on any
// number of ranks gives each cell to its new owner and to the ranks that hold it as a proxy,
// with the very tree it had: the run goes on as if it had not stopped.
#pragma once

#include <mpi.h>

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "particles/particle_store.h"

namespace banyan::domain {

struct CellPacket {
  std::int32_t top = 0;
  std::array<std::uint64_t, particles::kSpeciesCount> count{};  ///< particles per species
  std::vector<std::byte> tree;                                    ///< Space::tree_of(top)
  std::vector<std::byte> particles;                               ///< particle_bytes()
};

/// Every field (all components) of particles [first[s], first[s] + count[s]) of each species,
/// species by species, field by field in store order.
std::vector<std::byte> particle_bytes(const particles::Particles& p,
                                      const std::array<std::size_t, particles::kSpeciesCount>& first,
                                      const std::array<std::uint64_t, particles::kSpeciesCount>& count);

/// The particles of the packets, in their order, into p's empty stores: each store sized for
/// all of them first (one resize, not one a packet: a store's components are each one run, so
/// growing it moves every earlier row). Throws std::runtime_error when a packet's sizes do not
/// fit.
void place_particles(particles::Particles& p, const std::vector<CellPacket>& packets);

/// Sends each packet to the ranks `recipients[packet.top]` (collective: exchange_bytes, in
/// MPI_Alltoallv rounds of at most `max_bytes_per_message` per pair of ranks; 0: what MPI's int
/// counts allow) and returns the packets this rank received, by increasing top cell.
std::vector<CellPacket> route_packets(const std::vector<CellPacket>& mine,
                                      const std::vector<std::vector<std::int32_t>>& recipients, MPI_Comm comm,
                                      std::int64_t max_bytes_per_message = 0);

}  // namespace banyan::domain
