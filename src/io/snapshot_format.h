// What the snapshot writer (snapshot.cpp) and the initial-conditions reader (snapshot_read.cpp)
// share: the GADGET/SWIFT layout's constants and small helpers. Internal to src/io.
#pragma once

#include <mpi.h>

#include <array>
#include <charconv>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/hdf5_file.h"
#include "particles/particle_store.h"

namespace banyan::io::detail {

using particles::DataType;
using particles::Field;
using particles::FieldInfo;
using particles::Particles;
using particles::ParticleStore;

/// GADGET's particle types PartType0..5; Banyan uses 0 (gas) and 1 (collisionless).
constexpr int kGadgetTypes = 6;
/// Rows converted per block between the store's component-major and the file's row-major layout.
/// A write holds up to three blocks of a field at once (the row-major buffer, a predicted
/// field's values, the prediction's piece): at 16384 rows 1.2 MB for a vector of doubles, small
/// beside the particles, and large enough that HDF5's per-call cost does not show.
constexpr std::size_t kBlockRows = std::size_t(1) << 14;
/// /Code "SmoothingLength convention" values.
constexpr const char* kSupportRadius = "support radius";
constexpr const char* kSmoothingLengthH = "h";
/// What an initial-conditions file carries (each when the store has it).
constexpr Field kIcFields[] = {Field::coordinates,  Field::velocities,       Field::masses,
                               Field::particle_ids, Field::smoothing_length, Field::internal_energy};

using Counts = std::array<std::uint64_t, kGadgetTypes>;

inline std::string group_name(int species) { return "PartType" + std::to_string(species); }

inline std::size_t index_of(Field f) { return static_cast<std::size_t>(f); }

/// Calls f(T{}) with the C++ type of a stored element type.
template <class F>
inline decltype(auto) visit_type(DataType t, F&& f) {
  switch (t) {
    case DataType::f64:
      return f(double{});
    case DataType::f32:
      return f(float{});
    case DataType::i64:
      return f(std::int64_t{});
    case DataType::u64:
      return f(std::uint64_t{});
    case DataType::i8:
      return f(std::int8_t{});
  }
  throw std::logic_error("visit_type: unknown DataType");
}

/// Dataset shape of a field: N for scalars, N x components otherwise (GADGET layout).
inline std::vector<hsize_t> field_shape(std::size_t n, int components) {
  if (components == 1) return {hsize_t(n)};
  return {hsize_t(n), hsize_t(components)};
}

inline std::string shape_text(const std::vector<hsize_t>& dims) {
  if (dims.empty()) return "scalar";
  std::string out;
  for (std::size_t i = 0; i < dims.size(); ++i) out += (i ? " x " : "") + std::to_string(dims[i]);
  return out;
}

/// Shortest text that reads back as the same double.
inline std::string number_text(double v) {
  std::array<char, 32> buf;
  const auto end = std::to_chars(buf.data(), buf.data() + buf.size(), v).ptr;
  return std::string(buf.data(), end);
}

// ---------------------------------------------------------------------------------------------
// Many ranks. Every function taking a communicator is collective over it; MPI_COMM_NULL means
// one process alone, and then nothing here calls MPI (a plain `banyan run` has no MPI).

inline int rank_in(MPI_Comm comm) {
  int r = 0;
  if (comm != MPI_COMM_NULL) MPI_Comm_rank(comm, &r);
  return r;
}
inline int ranks_in(MPI_Comm comm) {
  int n = 1;
  if (comm != MPI_COMM_NULL) MPI_Comm_size(comm, &n);
  return n;
}

}  // namespace banyan::io::detail
