// Structure-of-arrays storage of one species' particles. Each allocated field is one aligned
// block; a vector field's components are consecutive arrays (x[0..n), y[0..n), z[0..n)) so
// every kernel reads contiguous memory. Only the fields the scene's modules need exist.
#pragma once

#include <array>
#include <cassert>
#include <cstddef>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "base/aligned.h"
#include "base/parallel.h"
#include "particles/fields.h"

namespace banyan::particles {

template <class T>
constexpr DataType data_type_of();
template <> constexpr DataType data_type_of<double>() { return DataType::f64; }
template <> constexpr DataType data_type_of<float>() { return DataType::f32; }
template <> constexpr DataType data_type_of<std::int64_t>() { return DataType::i64; }
template <> constexpr DataType data_type_of<std::uint64_t>() { return DataType::u64; }
template <> constexpr DataType data_type_of<std::int8_t>() { return DataType::i8; }

/// dst[i] = src[order[i]] for i < order.size(), elements of `elem` bytes (one component of a
/// field: the permutation's and the particle exchange's copy).
void gather(std::byte* dst, const std::byte* src, std::span<const std::size_t> order, std::size_t elem);

class ParticleStore {
 public:
  ParticleStore() = default;
  ParticleStore(Species species, std::vector<Field> fields);

  Species species() const { return species_; }
  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  /// Resizes every field; new entries are zero.
  void resize(std::size_t n);
  /// Resizes every field, leaving new entries unwritten: for a caller that writes every new
  /// entry of every field before reading it.
  void resize_for_overwrite(std::size_t n);

  bool has(Field f) const { return allocated_[static_cast<std::size_t>(f)]; }
  const std::vector<Field>& fields() const { return fields_; }

  /// Component `c` of field `f` as a contiguous array of size().
  template <class T>
  T* data(Field f, int c = 0) {
    assert(has(f) && info(f).type == data_type_of<T>() && c < info(f).components);
    return reinterpret_cast<T*>(storage_[static_cast<std::size_t>(f)].data()) + std::size_t(c) * size_;
  }
  template <class T>
  const T* data(Field f, int c = 0) const {
    return const_cast<ParticleStore*>(this)->data<T>(f, c);
  }
  /// Raw bytes of a whole field (all components), for I/O and checkpoints.
  std::span<std::byte> bytes(Field f);
  std::span<const std::byte> bytes(Field f) const;

  /// Reorders every field: new particle i is old particle order[i]; each field component is
  /// moved in blocks of rows on `parallel`'s workers.
  void permute(std::span<const std::size_t> order, const ParallelFor& parallel = {});
  /// A new store of this one's fields holding the particles `order` lists, in that order
  /// (repeats allowed): its particle i is this store's order[i].
  ParticleStore subset(std::span<const std::size_t> order) const;
  /// Becomes rows order[i] of the rows `kept` of this store followed by every row of
  /// `arrivals` (same fields; an index k < kept.size() names row kept[k], the others row
  /// k - kept.size() of arrivals): one gather per field component into the field's new array,
  /// in blocks of rows on `parallel`'s workers (what a rebuild after an exchange does in one
  /// pass, rather than gathering the kept rows and then permuting them; see PendingRows).
  void gather_from(std::span<const std::size_t> kept, const ParticleStore& arrivals,
                   std::span<const std::size_t> order, const ParallelFor& parallel = {});
  /// A store of `fields` (those this one has) holding the rows `kept` of this store followed by
  /// every row of `arrivals`: the few fields a rebuild sorts by, read before the others move.
  ParticleStore joined(std::span<const Field> fields, std::span<const std::size_t> kept,
                       const ParticleStore& arrivals) const;
  /// Appends every particle of `other`, which must have the same fields in the same order
  /// (else std::invalid_argument).
  void append(const ParticleStore& other);
  /// Appends particle `i` of `other` (same fields) to this store (O(size): for a few only).
  void append_from(const ParticleStore& other, std::size_t i);

  /// Memory of the allocated fields per particle, in bytes.
  std::size_t bytes_per_particle() const;

 private:
  Species species_ = Species::gas;
  std::size_t size_ = 0;
  std::vector<Field> fields_;
  std::array<bool, kFieldCount> allocated_{};
  /// Per field, its components one after the other (written before they are read: resize
  /// zeroes the new rows itself).
  std::array<UninitialisedVector<std::byte>, kFieldCount> storage_;
  void resize_fields(std::size_t n, bool zero);  ///< resize and resize_for_overwrite
};

/// All particles of a run: one store per species.
struct Particles {
  std::array<ParticleStore, kSpeciesCount> species;
  ParticleStore& gas() { return species[0]; }
  ParticleStore& collisionless() { return species[1]; }
  const ParticleStore& gas() const { return species[0]; }
  const ParticleStore& collisionless() const { return species[1]; }
  std::size_t total() const { return species[0].size() + species[1].size(); }

  /// Empty stores with the fields the modules need.
  static Particles for_modules(const scene::ModuleSet& modules);
};

/// The particles a store is to hold once they are put together, left apart by an exchange
/// (domain::ExchangeOptions::pending): per species the rows of the store that stay, in this
/// order, then every row of `arrivals`. Space::rebuild sorts them into their cells and gathers
/// each field into that order in one pass (ParticleStore::gather_from).
struct PendingRows {
  std::array<std::vector<std::size_t>, kSpeciesCount> kept;
  Particles arrivals;
  std::size_t size(int s) const { return kept[std::size_t(s)].size() + arrivals.species[std::size_t(s)].size(); }
};

/// Rows of each species' store as [first, last) ranges: e.g. the particles a rank owns, among
/// the copies of other ranks' particles it holds.
using RowRanges = std::array<std::vector<std::pair<std::size_t, std::size_t>>, kSpeciesCount>;

/// Pieces of work over ranges of rows: the ranges longer than `rows` cut into pieces of `rows`
/// (in order), and `grain` the number of pieces a task takes for about `rows` rows (short ranges,
/// such as the top cells of a rank, are taken several at a time).
struct RowPieces {
  std::vector<std::pair<std::size_t, std::size_t>> pieces;
  std::size_t grain = 1;
};
RowPieces row_pieces(const std::vector<std::pair<std::size_t, std::size_t>>& ranges, std::size_t rows);

}  // namespace banyan::particles
