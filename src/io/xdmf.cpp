// XDMF sidecars and the run's time series.
//
// Choices this file makes (checked with ParaView 5.11's XDMFReader, Xdmf3ReaderS and
// Xdmf3ReaderT by tests/io/check_paraview.py, and structurally by tests/io/check_xdmf.py):
//  - Each species is a Polyvertex topology of N elements of one node with an explicit
//    connectivity DataItem (/XdmfTopology/PartTypeN = 0..N-1): without it the Xdmf3 readers
//    build no cells, so ParaView's "Points" rendering is blank.
//  - 64-bit unsigned integers (ParticleIDs) are declared Int Precision="8": both readers read
//    UInt Precision="8" as 32-bit (IDs >= 2^32 came back as 4294967295). IDs below 2^63 read
//    back exactly.
//  - The sidecar and the time series are made from the file as written (read back), so both
//    describe exactly what the HDF5 file holds; times are /Header Time.
//  - A sidecar is a time series of one snapshot: the Xdmf3 readers report no time for a
//    snapshot's spatial collection alone, only for a temporal collection.
#include "io/xdmf.h"

#include <algorithm>
#include <charconv>
#include <cstdint>
#include <limits>
#include <map>
#include <mutex>
#include <sstream>
#include <string_view>

#include "io/atomic_file.h"

namespace banyan::io {
namespace {

/// GADGET's particle types PartType0..5.
constexpr int kGadgetTypes = 6;

/// Text with XML's special characters escaped, for attribute values and element text.
std::string xml_escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

/// Shortest text that reads back as the same double.
std::string number_text(double v) {
  char buf[32];
  const auto end = std::to_chars(buf, buf + sizeof buf, v).ptr;
  return std::string(buf, end);
}

const char* number_name(XdmfNumber n) {
  switch (n) {
    case XdmfNumber::Float:
      return "Float";
    case XdmfNumber::Int:
      return "Int";
    case XdmfNumber::UInt:
      return "UInt";
    case XdmfNumber::Char:
      return "Char";
    case XdmfNumber::UChar:
      return "UChar";
  }
  return "Float";
}

/// The XDMF type of a dataset's elements; nullopt for non-numbers.
std::optional<XdmfDataset> xdmf_type(const H5Dataset& ds) {
  XdmfDataset out;
  out.precision = int(ds.element_size());
  switch (ds.element_class()) {
    case H5Class::floating:
      out.number = XdmfNumber::Float;
      return out;
    case H5Class::integer:
      if (out.precision == 1)
        out.number = ds.is_signed() ? XdmfNumber::Char : XdmfNumber::UChar;
      else  // 64-bit unsigned as Int: the readers take UInt Precision="8" for 32 bits
        out.number = ds.is_signed() || out.precision == 8 ? XdmfNumber::Int : XdmfNumber::UInt;
      return out;
    default:
      return std::nullopt;
  }
}

/// A DataItem referring to dataset `path` (inside the group unless it starts with '/').
void data_item(std::ostringstream& os, const std::string& hdf5_name, const XdmfGrid& grid,
               const XdmfDataset& d, const std::string& indent) {
  os << indent << "<DataItem Dimensions=\"" << grid.count;
  if (d.components > 1) os << ' ' << d.components;
  const std::string path = d.name.starts_with('/') ? d.name : "/" + grid.group + "/" + d.name;
  os << "\" NumberType=\"" << number_name(d.number) << "\" Precision=\"" << d.precision
     << "\" Format=\"HDF\">" << xml_escape(hdf5_name) << ':' << xml_escape(path) << "</DataItem>\n";
}

/// XDMF attribute type of a dataset with `components` values per particle.
const char* attribute_type(int components) {
  if (components == 1) return "Scalar";
  if (components == 3) return "Vector";
  return "Matrix";
}

/// Geometry type of coordinates with `components` values per particle.
const char* geometry_type(int components) { return components == 2 ? "XY" : "XYZ"; }

void grid_text(std::ostringstream& os, const std::string& hdf5_name, const XdmfGrid& grid,
               const std::string& indent) {
  const std::string in1 = indent + "  ", in2 = indent + "    ";
  os << indent << "<Grid Name=\"" << grid.group << "\" GridType=\"Uniform\">\n";
  os << in1 << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << grid.count
     << "\" NodesPerElement=\"1\"";
  if (grid.vertices.name.empty()) {
    os << "/>\n";
  } else {
    os << ">\n";
    data_item(os, hdf5_name, grid, grid.vertices, in2);
    os << in1 << "</Topology>\n";
  }
  for (const auto& d : grid.datasets) {
    if (d.name != "Coordinates") continue;
    os << in1 << "<Geometry GeometryType=\"" << geometry_type(d.components) << "\">\n";
    data_item(os, hdf5_name, grid, d, in2);
    os << in1 << "</Geometry>\n";
  }
  for (const auto& d : grid.datasets) {
    if (d.name == "Coordinates") continue;
    os << in1 << "<Attribute Name=\"" << xml_escape(d.name) << "\" AttributeType=\""
       << attribute_type(d.components) << "\" Center=\"Node\">\n";
    data_item(os, hdf5_name, grid, d, in2);
    os << in1 << "</Attribute>\n";
  }
  os << indent << "</Grid>\n";
}

/// One snapshot's spatial collection named `name`.
void snapshot_text(std::ostringstream& os, const XdmfSnapshot& s, const std::string& name,
                   const std::string& indent) {
  os << indent << "<Grid Name=\"" << xml_escape(name)
     << "\" GridType=\"Collection\" CollectionType=\"Spatial\">\n"
     << indent << "  <Time Value=\"" << number_text(s.time) << "\"/>\n";
  for (const auto& grid : s.grids) grid_text(os, s.hdf5_name, grid, indent + "  ");
  os << indent << "</Grid>\n";
}

const char* kHead =
    "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"2.0\">\n  <Domain>\n";
const char* kTail = "  </Domain>\n</Xdmf>\n";

/// BASE and NNNN of a file named BASE_NNNN.hdf5.
struct SeriesName {
  std::string base;
  long long index = 0;
};

std::optional<SeriesName> series_name(const std::filesystem::path& file) {
  if (file.extension() != ".hdf5") return std::nullopt;
  const std::string stem = file.stem().string();
  const auto bar = stem.rfind('_');
  if (bar == std::string::npos || bar == 0 || bar + 1 == stem.size() || stem.size() - bar > 10)
    return std::nullopt;
  SeriesName out{stem.substr(0, bar), 0};
  const char* first = stem.data() + bar + 1;
  const char* last = stem.data() + stem.size();
  const auto [end, ec] = std::from_chars(first, last, out.index);
  if (ec != std::errc() || end != last ||
      !std::all_of(first, last, [](char c) { return c >= '0' && c <= '9'; }))
    return std::nullopt;
  return out;
}

/// One snapshot's entry in a time series: its spatial collection, named after its file.
std::string series_entry(const XdmfSnapshot& s) {
  std::ostringstream os;
  snapshot_text(os, s, std::filesystem::path(s.hdf5_name).stem().string(), "      ");
  return os.str();
}

/// A time series made of `entries` (series_entry texts).
std::string series_text(const std::vector<std::string>& entries) {
  const std::string
      open = "    <Grid Name=\"TimeSeries\" GridType=\"Collection\" CollectionType=\"Temporal\">\n",
      close = std::string("    </Grid>\n") + kTail;
  std::size_t size = std::string_view(kHead).size() + open.size() + close.size();
  for (const auto& e : entries) size += e.size();
  std::string out;
  out.reserve(size);
  out += kHead;
  out += open;
  for (const auto& e : entries) out += e;
  out += close;
  return out;
}

/// Series entries of snapshots already read, by path, with the size and time their file had:
/// each file is read once, and again only when it changes.
struct CachedEntry {
  std::uintmax_t size = 0;
  std::filesystem::file_time_type modified;
  std::string text;
};
std::mutex cache_mutex;
std::map<std::filesystem::path, CachedEntry> cache;

/// The series entry of `file`: `known` when given (the file just written, now at `at`, which a
/// rename into place leaves with its size and modification time), else from the cache or the file.
std::string cached_entry(const std::filesystem::path& file, const XdmfSnapshot* known = nullptr,
                         const std::filesystem::path& at = {}) {
  const auto& where = at.empty() ? file : at;
  const auto size = std::filesystem::file_size(where);
  const auto modified = std::filesystem::last_write_time(where);
  std::lock_guard lock(cache_mutex);
  auto it = cache.find(file);
  if (!known && it != cache.end() && it->second.size == size && it->second.modified == modified)
    return it->second.text;
  std::string text = series_entry(known ? *known : read_xdmf_snapshot(file));
  cache[file] = {size, modified, text};
  return text;
}

/// Writes `text` under a temporary name and renames it onto `file` (so readers never see half a
/// file), without flushing it to disk as write_text_atomic does: a series is rebuilt from the
/// snapshots at every write, and flushing a file that grows with the run (3.5 kB per snapshot)
/// made 500 small Sod snapshots take 14 s instead of 6 s (1.5 s without XDMF).
void write_text_renamed(const std::filesystem::path& file, const std::string& text) {
  const auto tmp = temporary_name(file);
  write_text(tmp, text);
  std::filesystem::rename(tmp, file);
}

}  // namespace

std::filesystem::path xdmf_path(const std::filesystem::path& snapshot) {
  auto out = snapshot;
  out.replace_extension(".xmf");
  return out;
}

XdmfSnapshot read_xdmf_snapshot(const std::filesystem::path& hdf5) {
  const H5File f = H5File::open(hdf5);
  XdmfSnapshot out;
  out.hdf5_name = hdf5.filename().string();
  if (!f.has("Header")) f.fail("missing group /Header");
  const H5Group header = f.open_group("Header");
  if (header.has_attribute("Time")) out.time = header.read_attribute<double>("Time").at(0);
  const bool has_topology = f.has(kXdmfTopologyGroup);
  for (int t = 0; t < kGadgetTypes; ++t) {
    const std::string name = "PartType" + std::to_string(t);
    if (!f.has(name)) continue;
    const H5Group g = f.open_group(name);
    if (!g.has("Coordinates") || !g.is_dataset("Coordinates")) continue;
    XdmfGrid grid;
    grid.group = name;
    const auto coords = g.open_dataset("Coordinates").shape();
    if (coords.empty() || coords[0] == 0) continue;
    grid.count = coords[0];
    for (const auto& link : g.links()) {
      if (!g.is_dataset(link)) continue;
      const H5Dataset ds = g.open_dataset(link);
      const auto dims = ds.shape();
      if (dims.empty() || dims.size() > 2 || dims[0] != grid.count) continue;
      auto d = xdmf_type(ds);
      if (!d) continue;
      d->name = link;
      d->components = dims.size() == 2 ? int(dims[1]) : 1;
      grid.datasets.push_back(*d);
    }
    if (has_topology) {
      const H5Group topology = f.open_group(kXdmfTopologyGroup);
      if (topology.has(name) && topology.is_dataset(name)) {
        const H5Dataset ds = topology.open_dataset(name);
        const auto dims = ds.shape();
        if (auto d = xdmf_type(ds); d && dims.size() == 1 && dims[0] == grid.count) {
          grid.vertices = *d;
          grid.vertices.name = "/" + std::string(kXdmfTopologyGroup) + "/" + name;
        }
      }
    }
    out.grids.push_back(std::move(grid));
  }
  return out;
}

std::string xdmf_text(const XdmfSnapshot& snapshot) { return xdmf_series_text({snapshot}); }

std::string xdmf_series_text(const std::vector<XdmfSnapshot>& snapshots) {
  std::vector<std::string> entries;
  for (const auto& s : snapshots) entries.push_back(series_entry(s));
  return series_text(entries);
}

std::optional<std::filesystem::path> xdmf_series_path(const std::filesystem::path& snapshot) {
  const auto name = series_name(snapshot.filename());
  if (!name) return std::nullopt;
  return snapshot.parent_path() / (name->base + "s.xmf");
}

void update_xdmf_series(const std::filesystem::path& snapshot, const XdmfSnapshot& written,
                        const std::filesystem::path& written_at) {
  const auto name = series_name(snapshot.filename());
  const auto series = xdmf_series_path(snapshot);
  if (!name || !series) return;
  const auto folder = snapshot.parent_path().empty() ? std::filesystem::path(".") : snapshot.parent_path();
  std::map<long long, std::filesystem::path> files;  // index order
  for (const auto& entry : std::filesystem::directory_iterator(folder)) {
    const auto other = series_name(entry.path().filename());
    if (!other || other->base != name->base || other->index > name->index || !entry.is_regular_file())
      continue;
    files[other->index] = entry.path();
  }
  // `snapshot` itself as written, whether or not it is in place yet (io::BackgroundCommit) or an
  // older file of its name still is.
  files[name->index] = snapshot;
  std::vector<std::string> entries;
  for (const auto& [index, file] : files) {
    try {
      entries.push_back(index == name->index ? cached_entry(file, &written, written_at) : cached_entry(file));
    } catch (const std::exception&) {
      // Not a snapshot (or damaged): not part of the series.
    }
  }
  write_text_renamed(*series, series_text(entries));
}

}  // namespace banyan::io
