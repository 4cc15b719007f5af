// banyan tradeoff: reading what a run wrote, and the errors against the reference run.
#include "app/commands/tradeoff_outputs.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <unordered_map>

#include "io/hdf5_file.h"

namespace banyan::app::tradeoff {

namespace fs = std::filesystem;

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  for (;;) {
    const auto p = s.find(sep, start);
    out.push_back(s.substr(start, p == std::string::npos ? std::string::npos : p - start));
    if (p == std::string::npos) return out;
    start = p + 1;
  }
}

// ---------------------------------------------------------------------------------------
// What a run wrote
// ---------------------------------------------------------------------------------------


static std::vector<Vec3> read_vectors(const io::H5Group& g, const char* name) {
  const auto flat = g.open_dataset(name).read_all<double>();
  std::vector<Vec3> out(flat.size() / 3);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {flat[3 * i], flat[3 * i + 1], flat[3 * i + 2]};
  return out;
}

Snapshot read_snapshot(const fs::path& file) {
  Snapshot s;
  auto f = io::H5File::open(file);
  const auto header = f.open_group("Header");
  s.time = header.read_attribute<double>("Time").at(0);
  s.dimension = header.read_attribute<int>("Dimension").at(0);
  const auto box = header.read_attribute<double>("BoxSize");
  for (int d = 0; d < 3; ++d) s.box[d] = box.size() == 1 ? (d < s.dimension ? box[0] : 1.0) : box.at(d);
  s.has_acceleration = true;
  for (int species = 0; species < 2; ++species) {
    const std::string name = "PartType" + std::to_string(species);
    if (!f.has(name)) continue;
    const auto g = f.open_group(name);
    const auto ids = g.open_dataset("ParticleIDs").read_all<std::uint64_t>();
    s.ids.insert(s.ids.end(), ids.begin(), ids.end());
    auto x = read_vectors(g, "Coordinates"), v = read_vectors(g, "Velocities");
    s.x.insert(s.x.end(), x.begin(), x.end());
    s.v.insert(s.v.end(), v.begin(), v.end());
    if (g.has("Acceleration")) {
      auto a = read_vectors(g, "Acceleration");
      s.a.insert(s.a.end(), a.begin(), a.end());
    } else {
      s.has_acceleration = false;
    }
    if (species == 0) {
      s.n_gas = ids.size();
      if (g.has("Density")) s.rho = g.open_dataset("Density").read_all<double>();
      if (g.has("SmoothingLength")) s.h = g.open_dataset("SmoothingLength").read_all<double>();
    }
  }
  s.has_acceleration = s.has_acceleration && s.a.size() == s.ids.size();
  return s;
}

std::vector<fs::path> snapshots_in(const fs::path& dir, const std::string& basename) {
  std::vector<fs::path> out;
  if (!fs::exists(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const auto name = e.path().filename().string();
    if (e.path().extension() == ".hdf5" && name.rfind(basename + "_", 0) == 0 &&
        name.size() == basename.size() + 1 + 4 + 5)
      out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}


EnergyHistory read_statistics(const fs::path& file) {
  EnergyHistory h;
  std::ifstream in(file);
  std::string line;
  if (!std::getline(in, line)) return h;
  const auto head = split(line, ',');
  auto col = [&](const char* name) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < head.size(); ++i)
      if (head[i] == name) return i;
    return std::nullopt;
  };
  const auto tot = col("e_tot"), kin = col("e_kin"), inte = col("e_int"), pot = col("e_pot");
  if (!tot || !kin || !inte || !pot) return h;
  while (std::getline(in, line)) {
    const auto f = split(line, ',');
    if (f.size() != head.size()) continue;
    h.e_tot.push_back(std::strtod(f[*tot].c_str(), nullptr));
    h.e_scale.push_back(std::fabs(std::strtod(f[*kin].c_str(), nullptr)) +
                        std::fabs(std::strtod(f[*inte].c_str(), nullptr)) +
                        std::fabs(std::strtod(f[*pot].c_str(), nullptr)));
  }
  return h;
}


LogFacts read_log(const fs::path& file) {
  LogFacts f;
  std::ifstream in(file);
  std::string line;
  bool counted_first = false;
  while (std::getline(in, line)) {
    if (line.rfind("step ", 0) == 0) {
      const auto u = line.find("updated ");
      if (u == std::string::npos) continue;
      const char* p = line.c_str() + u + 8;
      char* end = nullptr;
      const double updated = std::strtod(p, &end);
      // The first force computation updates every particle before step 1: count it once.
      if (!counted_first && *end == '/') {
        f.updates += std::strtod(end + 1, nullptr);
        counted_first = true;
      }
      f.updates += updated;
      ++f.steps;
    } else if (auto m = line.find("memory estimate: "); m != std::string::npos) {
      f.particle_mib = std::strtod(line.c_str() + m + 17, nullptr);
    } else if (auto h = line.find("peak resident memory: "); h != std::string::npos) {
      f.peak_mib = std::strtod(line.c_str() + h + 22, nullptr);
    }
  }
  return f;
}

// ---------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------

/// For each particle of `s`, its index in `ref` by ParticleIDs (npos when absent).
static std::vector<std::size_t> match_ids(const Snapshot& s, const Snapshot& ref) {
  std::unordered_map<std::uint64_t, std::size_t> index;
  index.reserve(ref.ids.size());
  for (std::size_t i = 0; i < ref.ids.size(); ++i) index.emplace(ref.ids[i], i);
  std::vector<std::size_t> out(s.ids.size(), std::string::npos);
  for (std::size_t i = 0; i < s.ids.size(); ++i)
    if (auto it = index.find(s.ids[i]); it != index.end()) out[i] = it->second;
  return out;
}

static double norm(const Vec3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

bool same_initial_conditions(const Snapshot& s, const Snapshot& ref) {
  if (s.ids.size() != ref.ids.size()) return false;
  const auto match = match_ids(s, ref);
  const double tol = 1e-12 * std::max({ref.box[0], ref.box[1], ref.box[2]});
  for (std::size_t i = 0; i < s.ids.size(); ++i) {
    if (match[i] == std::string::npos) return false;
    for (int k = 0; k < 3; ++k)
      if (!(std::fabs(s.x[i][k] - ref.x[match[i]][k]) <= tol)) return false;
  }
  return true;
}

Spread acceleration_errors(const Snapshot& s, const Snapshot& ref) {
  if (!s.has_acceleration || !ref.has_acceleration) return {kNaN, kNaN, kNaN};
  double a_max = 0;
  for (const auto& a : ref.a) a_max = std::max(a_max, norm(a));
  const auto match = match_ids(s, ref);
  std::vector<double> rel;
  rel.reserve(s.ids.size());
  for (std::size_t i = 0; i < s.ids.size(); ++i) {
    if (match[i] == std::string::npos) continue;
    const Vec3& ar = ref.a[match[i]];
    const double an = norm(ar);
    if (!(an > 1e-6 * a_max)) continue;
    rel.push_back(norm({s.a[i][0] - ar[0], s.a[i][1] - ar[1], s.a[i][2] - ar[2]}) / an);
  }
  return spread(std::move(rel));
}


Drift energy_drift(const EnergyHistory& h) {
  if (h.e_tot.size() < 2) return {};
  const double scale = std::fabs(h.e_tot[0]) > 0 ? std::fabs(h.e_tot[0]) : h.e_scale[0];
  if (!(scale > 0)) return {};
  Drift d{0, std::fabs(h.e_tot.back() - h.e_tot[0]) / scale};
  for (double e : h.e_tot) d.max = std::max(d.max, std::fabs(e - h.e_tot[0]) / scale);
  return d;
}


FinalDifference final_difference(const Snapshot& s, const Snapshot& ref, bool periodic) {
  FinalDifference d;
  if (std::fabs(s.time - ref.time) > 1e-9 * std::max(1.0, std::fabs(ref.time))) return d;
  const auto match = match_ids(s, ref);
  double drho = 0, rho_sum = 0, dx = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < s.ids.size(); ++i) {
    const std::size_t j = match[i];
    if (j == std::string::npos) continue;
    Vec3 delta;
    for (int k = 0; k < 3; ++k) {
      delta[k] = s.x[i][k] - ref.x[j][k];
      if (periodic && k < s.dimension) delta[k] -= s.box[k] * std::round(delta[k] / s.box[k]);
    }
    dx += norm(delta);
    ++n;
    if (i < s.n_gas && j < ref.n_gas && i < s.rho.size() && j < ref.rho.size()) {
      drho += std::fabs(s.rho[i] - ref.rho[j]);
      rho_sum += std::fabs(ref.rho[j]);
    }
  }
  if (rho_sum > 0) d.rho = drho / rho_sum;
  Vec3 c{0, 0, 0};
  for (const auto& x : ref.x)
    for (int k = 0; k < 3; ++k) c[k] += x[k] / double(ref.x.size());
  double r2 = 0;
  for (const auto& x : ref.x) r2 += std::pow(norm({x[0] - c[0], x[1] - c[1], x[2] - c[2]}), 2);
  const double rms = std::sqrt(r2 / double(std::max<std::size_t>(1, ref.x.size())));
  if (n > 0 && rms > 0) d.pos = dx / double(n) / rms;
  return d;
}

}  // namespace banyan::app::tradeoff
