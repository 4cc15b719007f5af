#include "io/checkpoint.h"

#include <cstdio>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <vector>

#include "base/error.h"
#include "io/atomic_file.h"

namespace banyan::io {
namespace {

constexpr char kMagic[8] = {'B', 'A', 'N', 'Y', 'A', 'N', 'C', 'K'};
/// 3: each leaf cell carries its drift tick and what was measured then (drift on demand).
/// 4: the run state carries the segment of the time-line (a restart may extend time_end).
constexpr std::uint32_t kVersion = 4;
/// Oldest version still read: 3 (its run state has no segment; the parameters give it).
constexpr std::uint32_t kOldestVersion = 3;

/// The run state as version 3 wrote it.
struct RunStateV3 {
  long long step = 0;
  std::int64_t ti_current = 0;
  int next_snapshot_index = 0;
  std::int64_t ti_next_snapshot = 0;
  std::int64_t ti_next_statistics = 0;
  double wall_seconds = 0;
  std::uint64_t statistics_bytes = 0;
};

/// FNV-1a, 64 bit (Fowler, Noll, Vo): cheap and detects truncation and bit flips.
std::uint64_t fnv1a(const std::byte* p, std::size_t n, std::uint64_t h = 1469598103934665603ull) {
  for (std::size_t i = 0; i < n; ++i) {
    h ^= static_cast<std::uint64_t>(p[i]);
    h *= 1099511628211ull;
  }
  return h;
}

class Writer {
 public:
  void raw(const void* p, std::size_t n) {
    const auto* b = static_cast<const std::byte*>(p);
    buf_.insert(buf_.end(), b, b + n);
  }
  template <class T>
  void pod(const T& v) {
    raw(&v, sizeof v);
  }
  void string(const std::string& s) {
    pod<std::uint64_t>(s.size());
    raw(s.data(), s.size());
  }
  std::vector<std::byte>& bytes() { return buf_; }

 private:
  std::vector<std::byte> buf_;
};

class Reader {
 public:
  Reader(const std::vector<std::byte>& b, std::string file) : b_(b), file_(std::move(file)) {}
  void raw(void* p, std::size_t n) {
    if (pos_ + n > b_.size()) throw InputError(file_ + ": checkpoint is truncated");
    std::memcpy(p, b_.data() + pos_, n);
    pos_ += n;
  }
  template <class T>
  T pod() {
    T v;
    raw(&v, sizeof v);
    return v;
  }
  std::string string() {
    auto n = pod<std::uint64_t>();
    if (n > b_.size()) throw InputError(file_ + ": checkpoint is corrupt (string length)");
    std::string s(n, '\0');
    raw(s.data(), n);
    return s;
  }

 private:
  const std::vector<std::byte>& b_;
  std::string file_;
  std::size_t pos_ = 0;
};

}  // namespace

std::filesystem::path checkpoint_file(const std::filesystem::path& dir) { return dir / "checkpoint.bin"; }

void write_checkpoint(const std::filesystem::path& dir, const std::string& parameters_yaml,
                      const RunState& state, const particles::Particles& particles,
                      std::span<const std::byte> space_state, const std::string& file_name) {
  std::filesystem::create_directories(dir);
  Writer w;
  w.raw(kMagic, sizeof kMagic);
  w.pod(kVersion);
  w.string(parameters_yaml);
  w.pod(state);
  for (const auto& store : particles.species) {
    w.pod<std::int32_t>(static_cast<int>(store.species()));
    w.pod<std::uint64_t>(store.size());
    w.pod<std::uint32_t>(static_cast<std::uint32_t>(store.fields().size()));
    for (auto f : store.fields()) {
      auto bytes = store.bytes(f);
      w.pod<std::uint32_t>(static_cast<std::uint32_t>(f));
      w.pod<std::uint64_t>(bytes.size());
      w.raw(bytes.data(), bytes.size());
    }
  }
  w.pod<std::uint64_t>(space_state.size());
  w.raw(space_state.data(), space_state.size());
  const std::uint64_t sum = fnv1a(w.bytes().data(), w.bytes().size());
  w.pod(sum);

  const auto final_path = dir / file_name;
  const auto tmp = temporary_name(final_path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(w.bytes().data()),
              static_cast<std::streamsize>(w.bytes().size()));
    if (!out) throw std::runtime_error("cannot write checkpoint " + tmp.string());
  }
  commit_file(tmp, final_path);
}

namespace {
Checkpoint read_checkpoint_file(const std::filesystem::path& file);

/// The parts of a checkpoint by several ranks in `dir`: their count N (0 when there is none);
/// InputError when some of 0 .. N-1 are missing or parts of two rank counts are there.
int checkpoint_parts(const std::filesystem::path& dir) {
  int ranks = 0;
  std::vector<int> seen;
  if (!std::filesystem::is_directory(dir)) return 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    int r = -1, n = 0;
    char tail = 0;
    const std::string name = e.path().filename().string();
    if (std::sscanf(name.c_str(), "checkpoint_%d_of_%d.bi%c", &r, &n, &tail) != 3 || tail != 'n' ||
        name != checkpoint_part_name(r, n))
      continue;
    if (ranks && n != ranks)
      throw InputError(dir.string() + ": parts of checkpoints of " + std::to_string(ranks) + " and " +
                       std::to_string(n) + " ranks; remove the older");
    ranks = n;
    seen.push_back(r);
  }
  std::sort(seen.begin(), seen.end());
  for (int r = 0; r < ranks; ++r)
    if (r >= int(seen.size()) || seen[std::size_t(r)] != r)
      throw InputError(dir.string() + ": " + checkpoint_part_name(r, ranks) + " is missing (a checkpoint of " +
                       std::to_string(ranks) + " ranks)");
  return ranks;
}
}  // namespace

std::string checkpoint_part_name(int rank, int ranks) {
  return "checkpoint_" + std::to_string(rank) + "_of_" + std::to_string(ranks) + ".bin";
}

Checkpoint read_checkpoint_share(const std::filesystem::path& dir_in, int rank, int ranks, const std::string& subdir) {
  std::filesystem::path dir = dir_in;
  if (!std::filesystem::exists(checkpoint_file(dir)) && checkpoint_parts(dir) == 0 &&
      (std::filesystem::exists(checkpoint_file(dir / subdir)) || checkpoint_parts(dir / subdir) > 0))
    dir = dir / subdir;
  const int parts = checkpoint_parts(dir);
  if (parts == 0) return read_checkpoint_file(checkpoint_file(dir));
  if (std::filesystem::exists(checkpoint_file(dir)))
    throw InputError(dir.string() + ": both a one-rank checkpoint (checkpoint.bin) and one of " + std::to_string(parts) +
                     " ranks; remove the older");
  Checkpoint out;
  bool any = false;
  std::size_t header_end = 0;
  for (int k = rank; k < parts || (!any && k == rank); k += ranks) {
    const bool keep = k < parts;
    const auto file = dir / checkpoint_part_name(keep ? k : 0, parts);
    Checkpoint c = read_checkpoint_file(file);
    const auto& t = c.space_state;
    std::uint64_t header = 0;
    if (t.size() < sizeof kCellTreesMagic + sizeof header || std::memcmp(t.data(), kCellTreesMagic, sizeof kCellTreesMagic) != 0)
      throw InputError(file.string() + ": not a part of a checkpoint of several ranks (no cell trees)");
    std::memcpy(&header, t.data() + sizeof kCellTreesMagic, sizeof header);
    const std::size_t end = sizeof kCellTreesMagic + sizeof header + header;
    if (end > t.size()) throw InputError(file.string() + ": checkpoint is corrupt (cell trees header)");
    if (!any) {
      out.parameters_yaml = c.parameters_yaml;
      out.state = c.state;
      out.space_state.assign(t.begin(), t.begin() + std::ptrdiff_t(end));
      header_end = end;
      for (int s = 0; s < particles::kSpeciesCount; ++s)
        out.particles.species[s] = particles::ParticleStore(c.particles.species[s].species(), c.particles.species[s].fields());
      any = true;
    } else if (c.state.step != out.state.step || c.state.ti_current != out.state.ti_current ||
               c.parameters_yaml != out.parameters_yaml ||
               !std::equal(t.begin(), t.begin() + std::ptrdiff_t(end), out.space_state.begin(),
                           out.space_state.begin() + std::ptrdiff_t(header_end))) {
      throw InputError(file.string() + ": a part of another checkpoint than " +
                       (dir / checkpoint_part_name(rank, parts)).string() + " (step " + std::to_string(c.state.step) +
                       " against " + std::to_string(out.state.step) + ")");
    }
    if (!keep) break;
    out.space_state.insert(out.space_state.end(), t.begin() + std::ptrdiff_t(end), t.end());
    for (int s = 0; s < particles::kSpeciesCount; ++s) out.particles.species[s].append(c.particles.species[s]);
  }
  return out;
}

Checkpoint read_checkpoint(const std::filesystem::path& dir_in, const std::string& subdir) {
  std::filesystem::path dir = dir_in;
  if (!std::filesystem::exists(checkpoint_file(dir)) &&
      std::filesystem::exists(checkpoint_file(dir / subdir)))
    dir = dir / subdir;
  return read_checkpoint_file(checkpoint_file(dir));
}

namespace {
Checkpoint read_checkpoint_file(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw InputError(file.string() + ": no checkpoint found");
  in.seekg(0, std::ios::end);
  std::vector<std::byte> bytes(static_cast<std::size_t>(std::max<std::streamoff>(in.tellg(), 0)));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  const std::string name = file.string();
  if (bytes.size() < sizeof kMagic + sizeof(std::uint64_t) ||
      std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    throw InputError(name + ": not a Banyan checkpoint (bad magic or truncated)");
  std::uint64_t stored;
  std::memcpy(&stored, bytes.data() + bytes.size() - sizeof stored, sizeof stored);
  if (fnv1a(bytes.data(), bytes.size() - sizeof stored) != stored)
    throw InputError(name +
                     ": checkpoint checksum mismatch: the file is truncated or corrupt; refusing to restart");
  Reader r(bytes, name);
  char magic[8];
  r.raw(magic, sizeof magic);
  const auto version = r.pod<std::uint32_t>();
  if (version < kOldestVersion || version > kVersion)
    throw InputError(name + ": checkpoint version " + std::to_string(version) + " not supported (expected " +
                     std::to_string(kOldestVersion) + " to " + std::to_string(kVersion) + ")");
  Checkpoint c;
  c.parameters_yaml = r.string();
  if (version == 3) {
    const auto old = r.pod<RunStateV3>();
    c.state.step = old.step;
    c.state.ti_current = old.ti_current;
    c.state.next_snapshot_index = old.next_snapshot_index;
    c.state.ti_next_snapshot = old.ti_next_snapshot;
    c.state.ti_next_statistics = old.ti_next_statistics;
    c.state.wall_seconds = old.wall_seconds;
    c.state.statistics_bytes = old.statistics_bytes;
  } else {
    c.state = r.pod<RunState>();
  }
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const int species = r.pod<std::int32_t>();
    if (species != s) throw InputError(name + ": checkpoint is corrupt (species order)");
    const auto n = r.pod<std::uint64_t>();
    const auto nfields = r.pod<std::uint32_t>();
    std::vector<particles::Field> fields;
    std::vector<std::vector<std::byte>> data;
    for (std::uint32_t k = 0; k < nfields; ++k) {
      const auto f = r.pod<std::uint32_t>();
      if (f >= particles::kFieldCount) throw InputError(name + ": checkpoint is corrupt (field id)");
      const auto size = r.pod<std::uint64_t>();
      const auto& fi = particles::info(static_cast<particles::Field>(f));
      if (size != n * particles::size_of(fi.type) * fi.components)
        throw InputError(name + ": checkpoint is corrupt (size of field " + std::string(fi.name) + ")");
      fields.push_back(static_cast<particles::Field>(f));
      data.emplace_back(size);
      r.raw(data.back().data(), size);
    }
    auto& store = c.particles.species[s];
    store = particles::ParticleStore(static_cast<particles::Species>(s), fields);
    store.resize(n);
    for (std::size_t k = 0; k < fields.size(); ++k)
      std::memcpy(store.bytes(fields[k]).data(), data[k].data(), data[k].size());
  }
  const auto space_bytes = r.pod<std::uint64_t>();
  if (space_bytes > bytes.size()) throw InputError(name + ": checkpoint is corrupt (space state size)");
  c.space_state.resize(space_bytes);
  r.raw(c.space_state.data(), space_bytes);
  return c;
}
}  // namespace

}  // namespace banyan::io
