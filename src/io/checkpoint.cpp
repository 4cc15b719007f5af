#include "io/checkpoint.h"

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
                      std::span<const std::byte> space_state) {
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

  const auto final_path = checkpoint_file(dir);
  const auto tmp = temporary_name(final_path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(w.bytes().data()),
              static_cast<std::streamsize>(w.bytes().size()));
    if (!out) throw std::runtime_error("cannot write checkpoint " + tmp.string());
  }
  commit_file(tmp, final_path);
}

Checkpoint read_checkpoint(const std::filesystem::path& dir_in, const std::string& subdir) {
  std::filesystem::path dir = dir_in;
  if (!std::filesystem::exists(checkpoint_file(dir)) &&
      std::filesystem::exists(checkpoint_file(dir / subdir)))
    dir = dir / subdir;
  const auto file = checkpoint_file(dir);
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

}  // namespace banyan::io
