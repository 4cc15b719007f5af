// Parallel I/O (io/parallel_layout.h, io/snapshot.h) under mpirun on 1, 2 and 3 ranks.
//
// Snapshots: every rank builds the same particles with a generator, keeps those of the top cells
// an owner rule gives it, in (top cell, original order), and the ranks write one file together
// with the MPI-IO driver; rank 0 writes the one-process file from all the particles in the same
// order, and h5diff must find no difference (every dataset and attribute), the XDMF sidecars and
// the series must be the same text, and on one rank the two files must be the same bytes.
// Initial conditions: the slabs the ranks read of a file are, together, the whole read, bit for
// bit; a bad file throws the same InputError on every rank.
#define BOOST_TEST_MODULE parallel_io
#define BOOST_TEST_NO_MAIN
#include <mpi.h>

#include <algorithm>
#include <bit>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "base/error.h"
#include "domain/exchange.h"
#include "ics/generators.h"
#include "io/hdf5_file.h"
#include "io/parallel_layout.h"
#include "io/snapshot.h"
#include "scene/parameters.h"
#include "scene/scene.h"
#include "support/test_support.h"
#include "support/mpi_test.h"

using namespace banyan;
using namespace banyan::testing::mpi_test;
using particles::Field;
using particles::Particles;
using particles::ParticleStore;
namespace fs = std::filesystem;

namespace {

constexpr int kSpecies = particles::kSpeciesCount;


/// A fresh folder for one case, made by rank 0 and known to every rank.
fs::path shared_dir(const std::string& name) {
  std::string path;
  if (my_rank() == 0) path = testing::scratch_dir(name + "_np" + std::to_string(ranks())).string();
  int length = int(path.size());
  MPI_Bcast(&length, 1, MPI_INT, 0, world());
  path.resize(std::size_t(length));
  MPI_Bcast(path.data(), length, MPI_CHAR, 0, world());
  return path;
}

/// The same particles on every rank: a 16^3 lattice of gas from the `uniform` generator and
/// `n_dm` collisionless particles in [lo, lo + side)^3 (IDs after the gas'), every field filled.
Particles make_particles(std::size_t n_dm, double lo = 0, double side = 1) {
  const std::string yaml =
      "Scene:\n  hydro: true\n  self_gravity: true\nPhysicalConstants:\n  G: 1\nTimeIntegration:\n"
      "  time_end: 1\nInitialConditions:\n  generator: uniform\n";
  const auto params = scene::Parameters::from_string(yaml, "pio.yml", {"InitialConditions:n:16"});
  Particles p = Particles::for_modules(all_modules());
  ics::generate("uniform", params, p);
  ParticleStore& dm = p.collisionless();
  dm.resize(n_dm);
  for (std::size_t i = 0; i < n_dm; ++i) {
    for (int d = 0; d < 3; ++d) {
      dm.data<double>(Field::coordinates, d)[i] = lo + side * double(mix(i * 3 + d) >> 11) * 0x1p-53;
      dm.data<double>(Field::velocities, d)[i] = double(mix(i * 3 + d + 99) >> 11) * 0x1p-53 - 0.5;
    }
    dm.data<double>(Field::masses)[i] = 1.0 / double(n_dm);
    dm.data<std::uint64_t>(Field::particle_ids)[i] = p.gas().size() + 1 + i;
  }
  for (auto& s : p.species) fill_other_fields(s);
  return p;
}

/// The snapshot's scene: a periodic unit box; units GADGET's (default) or internal.
scene::Scene make_scene(bool internal_units) {
  std::string yaml =
      "Scene:\n  hydro: true\n  self_gravity: false\n  boundary: periodic\nTimeIntegration:\n  time_end: "
      "1.0\n"
      "InitialConditions:\n  generator: uniform\nInternalUnitSystem:\n  UnitLength_in_cgs: 3.0857e21\n"
      "  UnitMass_in_cgs: 1.989e43\n  UnitVelocity_in_cgs: 1e5\n";
  if (internal_units) yaml += "Snapshots:\n  units: internal\n";
  auto s = scene::Scene::from(scene::Parameters::from_string(yaml, "pio_scene.yml"));
  s.set_box({1.0, 1.0, 1.0});
  return s;
}

io::SnapshotInfo make_info(int index) {
  io::SnapshotInfo info;
  info.time = 0.125 * index;
  info.step = 10 * index;
  info.output_index = index;
  info.simd_target = "test";
  info.kernel = "cubic_spline";
  info.kernel_support_factor = 1.8257;
  return info;
}

/// 4 x 4 x 4 top cells over the periodic unit box.
domain::TopGrid make_grid() {
  domain::TopGrid g;
  g.dimension = 3;
  g.periodic = true;
  g.box = {1, 1, 1};
  g.dims = {4, 4, 4};
  g.width = {0.25, 0.25, 0.25};
  return g;
}

/// Owner rules: x columns in slabs, a scatter, and one that leaves the last rank nothing.
std::vector<std::int32_t> slab_owner(const domain::TopGrid& g, int n) {
  std::vector<std::int32_t> owner(g.cells());
  for (std::size_t c = 0; c < owner.size(); ++c)
    owner[c] = std::int32_t(std::int64_t(c % g.dims[0]) * n / g.dims[0]);
  return owner;
}
std::vector<std::int32_t> scattered_owner(const domain::TopGrid& g, int n) {
  std::vector<std::int32_t> owner(g.cells());
  for (std::size_t c = 0; c < owner.size(); ++c) owner[c] = std::int32_t(mix(c + 77) % std::uint64_t(n));
  return owner;
}
std::vector<std::int32_t> last_rank_empty_owner(const domain::TopGrid& g, int n) {
  std::vector<std::int32_t> owner(g.cells());
  for (std::size_t c = 0; c < owner.size(); ++c) owner[c] = std::int32_t(n > 1 ? c % std::size_t(n - 1) : 0);
  return owner;
}

/// Store of particles `index` of `s`, in that order.
ParticleStore gather(const ParticleStore& s, const std::vector<std::size_t>& index) {
  ParticleStore out(s.species(), s.fields());
  out.resize(index.size());
  for (Field f : s.fields()) {
    const std::size_t elem = particles::size_of(particles::info(f).type);
    for (int c = 0; c < particles::info(f).components; ++c)
      for (std::size_t k = 0; k < index.size(); ++k)
        std::memcpy(out.bytes(f).data() + (c * index.size() + k) * elem,
                    s.bytes(f).data() + (c * s.size() + index[k]) * elem, elem);
  }
  return out;
}

/// The particles of the top cells `rank` owns (every rank's with rank < 0), in (top cell,
/// original order), and their counts per top cell.
struct Kept {
  Particles particles;
  io::TopCellCounts counts;
};
Kept keep(const Particles& full, const domain::TopGrid& grid, const std::vector<std::int32_t>& owner,
          int rank) {
  Kept out{Particles::for_modules(all_modules()), {}};
  for (int s = 0; s < kSpecies; ++s) {
    const ParticleStore& store = full.species[s];
    std::vector<std::size_t> cell(store.size()), index;
    for (std::size_t i = 0; i < store.size(); ++i) {
      cell[i] = grid.cell_of(position(store, i));
      if (rank < 0 || owner[cell[i]] == rank) index.push_back(i);
    }
    std::stable_sort(index.begin(), index.end(),
                     [&](std::size_t a, std::size_t b) { return cell[a] < cell[b]; });
    out.counts[s].assign(grid.cells(), 0);
    for (std::size_t i : index) ++out.counts[s][cell[i]];
    out.particles.species[s] = gather(store, index);
  }
  return out;
}

std::string file_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

/// Exit status of `h5diff a b` (0: no difference in any dataset or attribute), with its output.
int h5diff(const fs::path& a, const fs::path& b, std::string* out = nullptr) {
  return testing::run_command("h5diff " + a.string() + " " + b.string(), out);
}

/// The object paths of a file (groups and datasets), to see both files hold the same ones.
std::vector<std::string> object_paths(const io::H5Group& g, const std::string& prefix = "") {
  std::vector<std::string> out;
  for (const auto& name : g.links()) {
    out.push_back(prefix + "/" + name);
    if (!g.is_dataset(name)) {
      auto sub = object_paths(g.open_group(name), prefix + "/" + name);
      out.insert(out.end(), sub.begin(), sub.end());
    }
  }
  return out;
}

struct WriteCase {
  std::string name;
  Particles full;
  std::vector<std::int32_t> owner;
  bool internal_units = false;
  bool all_fields = false;
  bool xdmf = true;
  std::uint64_t max_rows_per_write = 0;
  int snapshots = 1;
};

/// Writes the case collectively and (rank 0) serially from all the particles in file order, and
/// compares the two. Returns the case's folder.
fs::path check_collective_equals_serial(const WriteCase& c) {
  const fs::path dir = shared_dir("pio_" + c.name);
  const domain::TopGrid grid = make_grid();
  const scene::Scene scene = make_scene(c.internal_units);
  const Kept mine = keep(c.full, grid, c.owner, my_rank());
  io::SnapshotLayout layout = io::layout_by_top_cell(mine.counts, world());
  layout.max_rows_per_write = c.max_rows_per_write;
  for (int s = 0; s < kSpecies; ++s) BOOST_TEST(layout.total[s] == c.full.species[s].size());
  std::uint64_t segments = 0;
  for (const auto& list : layout.segments) segments += list.size();
  segments = std::uint64_t(sum_over_ranks(std::int64_t(segments)));
  std::uint64_t held = mine.particles.total(), fewest = held;
  MPI_Allreduce(&held, &fewest, 1, MPI_UINT64_T, MPI_MIN, world());

  fs::create_directories(dir / "par");
  fs::create_directories(dir / "ser");
  MPI_Barrier(world());
  for (int k = 0; k < c.snapshots; ++k) {
    io::SnapshotInfo info = make_info(k);
    info.all_fields = c.all_fields;
    char name[32];
    std::snprintf(name, sizeof name, "snapshot_%04d.hdf5", k);
    io::write_snapshot(dir / "par" / name, scene, mine.particles, info, c.xdmf, layout);
    bool ok = true;
    if (my_rank() == 0) {
      const Kept all = keep(c.full, grid, c.owner, -1);
      io::write_snapshot(dir / "ser" / name, scene, all.particles, info, c.xdmf);
      std::string out;
      const int rc = h5diff(dir / "ser" / name, dir / "par" / name, &out);
      BOOST_TEST(rc == 0, c.name << " " << name << ": h5diff exit " << rc << ":\n" << out.substr(0, 2000));
      const auto ser = io::H5File::open(dir / "ser" / name), par = io::H5File::open(dir / "par" / name);
      BOOST_TEST(object_paths(ser) == object_paths(par), c.name << ": the files hold different objects");
      if (c.xdmf) {
        const fs::path xmf = fs::path(name).replace_extension(".xmf");
        BOOST_TEST(file_text(dir / "ser" / xmf) == file_text(dir / "par" / xmf),
                   c.name << ": sidecars differ");
        BOOST_TEST(file_text(dir / "ser" / "snapshots.xmf") == file_text(dir / "par" / "snapshots.xmf"));
      } else {
        BOOST_TEST(!fs::exists(dir / "par" / fs::path(name).replace_extension(".xmf")));
      }
      if (ranks() == 1)
        BOOST_TEST(file_text(dir / "ser" / name) == file_text(dir / "par" / name),
                   c.name << ": one rank's file is not the serial file byte for byte");
      std::vector<std::string> leftovers;
      for (const auto& e : fs::directory_iterator(dir / "par"))
        if (e.path().string().find(".tmp.") != std::string::npos) leftovers.push_back(e.path().string());
      BOOST_TEST(leftovers.empty(), "temporary files left: " << leftovers.size());
      ok = rc == 0;
      std::ostringstream os;
      os << c.name << " " << name << ": " << c.full.gas().size() << " gas + " << c.full.collisionless().size()
         << " collisionless, " << segments << " segments over the ranks, fewest on a rank " << fewest << ", "
         << fs::file_size(dir / "par" / name) << " bytes collective / " << fs::file_size(dir / "ser" / name)
         << " serial, h5diff exit " << rc;
      say(os.str());
    }
    BOOST_TEST(everywhere(ok));
  }
  return dir;
}

/// Byte-wise equality of rows [first, first + count) of `full` with all of `part`, every field.
bool same_rows(const ParticleStore& full, const ParticleStore& part, std::uint64_t first, std::string* why) {
  if (full.fields() != part.fields()) return *why = "different fields", false;
  for (Field f : full.fields()) {
    const std::size_t elem = particles::size_of(particles::info(f).type);
    for (int c = 0; c < particles::info(f).components; ++c)
      if (part.size() > 0 &&
          std::memcmp(full.bytes(f).data() + (c * full.size() + first) * elem,
                      part.bytes(f).data() + c * part.size() * elem, part.size() * elem) != 0)
        return *why = std::string(particles::info(f).name) + " differs", false;
  }
  return true;
}

/// Reads `file` whole and in slabs on every rank and checks that the slabs are the whole read's
/// rows, bit for bit, and that together they tile every species.
void check_slabs_equal_whole_read(const fs::path& file, double support_over_h, const std::string& what) {
  scene::ModuleSet modules;
  modules.hydro = modules.self_gravity = true;
  Particles whole = Particles::for_modules(modules), slab = Particles::for_modules(modules);
  const io::IcFileHeader header = io::read_initial_conditions(file, whole, support_over_h);
  const io::IcSlab got = io::read_initial_conditions_slab(file, slab, support_over_h, world());
  bool ok = got.header.smoothing_length_divisor == header.smoothing_length_divisor &&
            got.header.smoothing_length_origin == header.smoothing_length_origin &&
            got.header.box_size == header.box_size && got.header.dimension == header.dimension;
  BOOST_TEST(ok, what << ": the header differs");
  for (int s = 0; s < kSpecies; ++s) {
    const auto expect = domain::slab_range(whole.species[s].size(), my_rank(), ranks());
    BOOST_TEST(got.total[s] == whole.species[s].size());
    BOOST_TEST(got.first[s] == expect.first);
    BOOST_TEST(slab.species[s].size() == expect.count);
    std::string why;
    const bool same = slab.species[s].size() == expect.count &&
                      same_rows(whole.species[s], slab.species[s], got.first[s], &why);
    BOOST_TEST(same, what << " PartType" << s << ": " << why);
    ok = ok && same;
    // The slabs tile [0, N): each starts where the one before ends, the last ends at N.
    std::uint64_t end = got.first[s] + slab.species[s].size();
    std::vector<std::uint64_t> ends(ranks()), firsts(ranks());
    MPI_Allgather(&end, 1, MPI_UINT64_T, ends.data(), 1, MPI_UINT64_T, world());
    MPI_Allgather(&got.first[s], 1, MPI_UINT64_T, firsts.data(), 1, MPI_UINT64_T, world());
    BOOST_TEST(firsts[0] == 0u);
    for (int r = 1; r < ranks(); ++r) BOOST_TEST(firsts[r] == ends[r - 1]);
    BOOST_TEST(ends[ranks() - 1] == whole.species[s].size());
  }
  BOOST_TEST(everywhere(ok), what << ": some rank's slab differs from the whole read");
  say(what + ": " + std::to_string(whole.gas().size()) + " gas + " +
      std::to_string(whole.collisionless().size()) +
      " collisionless, slabs equal the whole read on every rank: " + (everywhere(ok) ? "yes" : "no"));
}

/// Runs `read` on every rank; true when each threw an InputError whose message holds every one
/// of `words` (and all the same message).
template <class Read>
bool throws_everywhere(Read&& read, const std::vector<std::string>& words, std::string* message) {
  bool ok = false;
  try {
    read();
    BOOST_ERROR("no InputError on rank " << my_rank());
  } catch (const InputError& e) {
    *message = e.what();
    ok = true;
    for (const auto& w : words) {
      const bool has = message->find(w) != std::string::npos;
      BOOST_TEST(has, "message '" << *message << "' lacks '" << w << "'");
      ok = ok && has;
    }
  } catch (const std::exception& e) {
    BOOST_ERROR("rank " << my_rank() << ": not an InputError: " << e.what());
  }
  // The same message everywhere: its length and bytes against rank 0's.
  std::string first = *message;
  int length = int(first.size());
  MPI_Bcast(&length, 1, MPI_INT, 0, world());
  first.resize(std::size_t(length));
  MPI_Bcast(first.data(), length, MPI_CHAR, 0, world());
  BOOST_TEST(first == *message,
             "rank " << my_rank() << " says '" << *message << "', rank 0 '" << first << "'");
  return everywhere(ok && first == *message);
}

/// Runs `f` on every rank; true when each threw std::invalid_argument.
template <class F>
bool invalid_everywhere(F&& f, std::string* message) {
  bool ok = false;
  try {
    f();
  } catch (const std::invalid_argument& e) {
    ok = true;
    *message = e.what();
  } catch (const std::exception& e) {
    *message = std::string("other exception: ") + e.what();
  }
  return everywhere(ok);
}

}  // namespace

// The layout puts every particle where the one-process file in top-cell order has it.
BOOST_AUTO_TEST_CASE(layout_by_top_cell_gives_the_file_order_of_cells) {
  const Particles full = make_particles(1500);
  const domain::TopGrid grid = make_grid();
  for (const auto& owner : {slab_owner(grid, ranks()), scattered_owner(grid, ranks())}) {
    const Kept mine = keep(full, grid, owner, my_rank()), all = keep(full, grid, owner, -1);
    const io::SnapshotLayout layout = io::layout_by_top_cell(mine.counts, world());
    bool ok = true;
    for (int s = 0; s < kSpecies; ++s) {
      ok = ok && layout.total[s] == full.species[s].size();
      std::uint64_t covered = 0, file_end = 0;
      for (const auto& g : layout.segments[s]) {
        ok = ok && g.count > 0 && g.file_first >= file_end && g.local_first == covered;
        for (std::uint64_t k = 0; k < g.count; ++k)
          ok = ok && ids(all.particles.species[s])[g.file_first + k] ==
                         ids(mine.particles.species[s])[g.local_first + k];
        covered += g.count;
        file_end = g.file_first + g.count;
      }
      ok = ok && covered == mine.particles.species[s].size();
    }
    BOOST_TEST(everywhere(ok), "a particle's row in the layout is not its row in the one-process file");
  }
  // A rank's cells next to each other in cell order make one segment.
  io::TopCellCounts counts;
  for (int s = 0; s < kSpecies; ++s) {
    counts[s].assign(8, 0);
    counts[s][2 * my_rank() % 8] = 3, counts[s][(2 * my_rank() + 1) % 8] = 2;
  }
  const io::SnapshotLayout joined = io::layout_by_top_cell(counts, world());
  if (ranks() <= 4) {
    BOOST_TEST(joined.segments[0].size() == 1u);
    BOOST_TEST(joined.segments[0][0].file_first == 5u * my_rank());
    BOOST_TEST(joined.total[1] == 5u * ranks());
  }
  // Different numbers of cells on the ranks: std::invalid_argument on every rank.
  io::TopCellCounts wrong;
  for (int s = 0; s < kSpecies; ++s) wrong[s].assign(my_rank() == 0 ? 9 : 8, 0);
  std::string message;
  if (ranks() > 1)
    BOOST_TEST(invalid_everywhere([&] { io::layout_by_top_cell(wrong, world()); }, &message), message);
  wrong[1].assign(5, 0);  // species of one rank with different cell counts
  BOOST_TEST(invalid_everywhere([&] { io::layout_by_top_cell(wrong, world()); }, &message), message);
}

// Two species, scattered cells, the XDMF sidecar and the run's series of two snapshots.
BOOST_AUTO_TEST_CASE(collective_snapshot_equals_the_serial_one_scattered_cells) {
  WriteCase c;
  c.name = "scattered";
  c.full = make_particles(1500);
  c.owner = scattered_owner(make_grid(), ranks());
  c.snapshots = 2;
  check_collective_equals_serial(c);
}

// Every field, internal units, slabs of columns, writes of at most 97 rows (the ranks make
// different numbers of writes; those that run out select nothing).
BOOST_AUTO_TEST_CASE(collective_snapshot_equals_the_serial_one_every_field_small_writes) {
  WriteCase c;
  c.name = "slabs_all_fields";
  c.full = make_particles(1500);
  c.owner = slab_owner(make_grid(), ranks());
  c.internal_units = true;
  c.all_fields = true;
  c.max_rows_per_write = 97;
  check_collective_equals_serial(c);
}

// A rank holding no particles at all, collisionless particles in one corner cell only (most
// ranks hold none of them), and a file without XDMF.
BOOST_AUTO_TEST_CASE(collective_snapshot_with_a_rank_holding_nothing) {
  WriteCase c;
  c.name = "empty_rank";
  c.full = make_particles(300, 0.02, 0.2);
  c.owner = last_rank_empty_owner(make_grid(), ranks());
  c.xdmf = false;
  c.max_rows_per_write = 1000;
  check_collective_equals_serial(c);
  if (ranks() > 1) {
    const Kept mine = keep(c.full, make_grid(), c.owner, my_rank());
    BOOST_TEST((my_rank() != ranks() - 1 || mine.particles.total() == 0u));
  }
}

// Gas only: no PartType1 group, as in the one-process file.
BOOST_AUTO_TEST_CASE(collective_snapshot_of_one_species) {
  WriteCase c;
  c.name = "gas_only";
  c.full = make_particles(0);
  c.owner = scattered_owner(make_grid(), ranks());
  const fs::path dir = check_collective_equals_serial(c);
  if (my_rank() == 0) {
    const auto f = io::H5File::open(dir / "par" / "snapshot_0000.hdf5");
    BOOST_TEST(!f.has("PartType1"));
  }
}

// h5diff sees order: the collective file against a serial file of the particles in store order.
BOOST_AUTO_TEST_CASE(h5diff_sees_a_different_order) {
  const Particles full = make_particles(200);
  const domain::TopGrid grid = make_grid();
  const auto owner = scattered_owner(grid, ranks());
  const fs::path dir = shared_dir("pio_order");
  const Kept mine = keep(full, grid, owner, my_rank());
  const scene::Scene scene = make_scene(false);
  io::write_snapshot(dir / "par.hdf5", scene, mine.particles, make_info(0), false,
                     io::layout_by_top_cell(mine.counts, world()));
  if (my_rank() == 0) {
    io::write_snapshot(dir / "store_order.hdf5", scene, full, make_info(0), false);
    BOOST_TEST(h5diff(dir / "store_order.hdf5", dir / "par.hdf5") == 1);
  }
}

// Layouts that do not write every row once are refused on every rank before any file exists.
BOOST_AUTO_TEST_CASE(bad_layouts_throw_on_every_rank) {
  const Particles full = make_particles(100);
  const domain::TopGrid grid = make_grid();
  const auto owner = scattered_owner(grid, ranks());
  const fs::path dir = shared_dir("pio_bad_layout");
  const Kept mine = keep(full, grid, owner, my_rank());
  const scene::Scene scene = make_scene(false);
  const io::SnapshotLayout good = io::layout_by_top_cell(mine.counts, world());
  std::string message;
  auto write = [&](const io::SnapshotLayout& layout, const Particles& p) {
    io::write_snapshot(dir / "bad.hdf5", scene, p, make_info(0), true, layout);
  };
  // Rank 0 forgets a segment.
  io::SnapshotLayout dropped = good;
  if (my_rank() == 0) dropped.segments[0].pop_back();
  BOOST_TEST(invalid_everywhere([&] { write(dropped, mine.particles); }, &message), message);
  say("dropped segment: " + message);
  // The totals say one row more than the ranks hold.
  io::SnapshotLayout more = good;
  more.total[0] += 1;
  BOOST_TEST(invalid_everywhere([&] { write(more, mine.particles); }, &message), message);
  say("total too large: " + message);
  if (ranks() > 1) {
    // Rank 1 writes its first rows where rank 0 writes its own: a hole and an overlap.
    io::SnapshotLayout overlap = good;
    if (my_rank() == 1) {
      auto& g = overlap.segments[0];
      g.front().file_first = good.segments[0].front().file_first == 0 ? 1 : 0;
      std::sort(g.begin(), g.end(), [](auto& a, auto& b) { return a.file_first < b.file_first; });
    }
    BOOST_TEST(invalid_everywhere([&] { write(overlap, mine.particles); }, &message), message);
    say("overlapping ranks: " + message);
    // A rank with another scene.
    const scene::Scene other = make_scene(my_rank() == 1);
    BOOST_TEST(
        invalid_everywhere(
            [&] { io::write_snapshot(dir / "bad.hdf5", other, mine.particles, make_info(0), true, good); },
            &message),
        message);
    say("scenes differ: " + message);
  }
  MPI_Barrier(world());
  BOOST_TEST(!fs::exists(dir / "bad.hdf5"));
  BOOST_TEST(!fs::exists(dir / "bad.xmf"));
}

// IC slabs of a banyan-ic file (IDs of one species missing: numbered by file index), of a
// SWIFT-layout file (h5py, float32, aliases, MassTable masses) and of a collective snapshot
// (support-radius convention) against the whole read.
BOOST_AUTO_TEST_CASE(ic_slabs_together_are_the_whole_read) {
  const fs::path dir = shared_dir("pio_ic_slabs");
  const Particles full = make_particles(1001);
  if (my_rank() == 0) {
    io::write_initial_conditions(dir / "banyan_ic.hdf5", full, {1, 1, 1}, 3);
    io::write_initial_conditions(dir / "no_dm_ids.hdf5", full, {1, 1, 1}, 3);
    io::H5File::open_rw(dir / "no_dm_ids.hdf5").open_group("PartType1").remove("ParticleIDs");
    std::string out;
    const std::string env = "env HOME=" + dir.string() + " PYTHONDONTWRITEBYTECODE=1 ";
    BOOST_TEST(testing::run_command(env + "/usr/bin/python3 " +
                                        testing::source_path("tests/io/make_swift_ics.py").string() + " " +
                                        (dir / "swift_ics.hdf5").string(),
                                    &out) == 0,
               out);
  }
  // A snapshot written by the ranks together, read back as initial conditions.
  const domain::TopGrid grid = make_grid();
  const Kept mine = keep(full, grid, scattered_owner(grid, ranks()), my_rank());
  io::write_snapshot(dir / "snapshot_0000.hdf5", make_scene(false), mine.particles, make_info(0), true,
                     io::layout_by_top_cell(mine.counts, world()));
  MPI_Barrier(world());
  check_slabs_equal_whole_read(dir / "banyan_ic.hdf5", 0, "banyan ic file");
  check_slabs_equal_whole_read(dir / "no_dm_ids.hdf5", 0, "banyan ic file without PartType1/ParticleIDs");
  check_slabs_equal_whole_read(dir / "swift_ics.hdf5", 0, "SWIFT-layout file");
  check_slabs_equal_whole_read(dir / "snapshot_0000.hdf5", 0, "collective snapshot as ICs");
}

// Faults of an IC file throw the same InputError on every rank, naming the file, the dataset
// and, for a bad value, the particle by its index in the file.
BOOST_AUTO_TEST_CASE(bad_ic_files_throw_on_every_rank) {
  const fs::path dir = shared_dir("pio_bad_ics");
  const Particles full = make_particles(50);
  const std::size_t n = full.gas().size();
  if (my_rank() == 0) {
    io::write_initial_conditions(dir / "no_velocities.hdf5", full, {1, 1, 1}, 3);
    io::H5File::open_rw(dir / "no_velocities.hdf5").open_group("PartType0").remove("Velocities");
    Particles bad = make_particles(50);
    bad.gas().data<double>(Field::internal_energy)[n - 1] = std::numeric_limits<double>::quiet_NaN();
    io::write_initial_conditions(dir / "nan_in_last_slab.hdf5", bad, {1, 1, 1}, 3);
    Particles twice = make_particles(50);
    twice.gas().data<std::uint64_t>(Field::particle_ids)[n - 1] =
        twice.gas().data<std::uint64_t>(Field::particle_ids)[0];
    io::write_initial_conditions(dir / "duplicate_ids.hdf5", twice, {1, 1, 1}, 3);
  }
  MPI_Barrier(world());
  scene::ModuleSet modules;
  modules.hydro = true;
  std::string message;
  auto read = [&](const std::string& name) {
    return [&, name] {
      Particles p = Particles::for_modules(modules);
      io::read_initial_conditions_slab(dir / name, p, 0, world());
    };
  };
  BOOST_TEST(throws_everywhere(read("no_velocities.hdf5"), {"no_velocities.hdf5", "PartType0", "Velocities"},
                               &message));
  say("missing dataset: " + message);
  BOOST_TEST(throws_everywhere(
      read("nan_in_last_slab.hdf5"),
      {"nan_in_last_slab.hdf5", "InternalEnergy", "particle " + std::to_string(n - 1)}, &message));
  say("NaN in the last rank's slab: " + message);
  const std::string twice_id = "ID " + std::to_string(ids(full.gas())[0]) + " ";
  BOOST_TEST(throws_everywhere(read("duplicate_ids.hdf5"), {"duplicate_ids.hdf5", "ParticleIDs", twice_id},
                               &message));
  say("duplicate IDs in two slabs: " + message);
  BOOST_TEST(throws_everywhere(read("missing.hdf5"), {"missing.hdf5", "no such file"}, &message));
}

int main(int argc, char* argv[]) { return banyan::testing::mpi_test::run_tests(argc, argv, "test_pio"); }
