// XDMF sidecars: small XML files that tell ParaView and VisIt how to read a snapshot's HDF5
// datasets as point clouds. Each species is a grid whose topology lists every particle as one
// vertex cell (explicit connectivity: ParaView's Xdmf3 readers build no cells without it), and
// a run's snapshots are also gathered in one time series (a temporal collection).
#pragma once

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "io/hdf5_file.h"

namespace banyan::io {

/// XDMF NumberType of a dataset's elements.
enum class XdmfNumber { Float, Int, UInt, Char, UChar };

/// One dataset that the sidecar exposes (the Geometry for "Coordinates", else an Attribute).
struct XdmfDataset {
  std::string name;  ///< dataset name inside the group, e.g. "Density"; a full path for vertices
  int components = 1;
  XdmfNumber number = XdmfNumber::Float;
  int precision = 8;  ///< bytes per element
};

/// One species group: its name, particle count, datasets and vertex list.
struct XdmfGrid {
  std::string group;  ///< e.g. "PartType0"
  std::size_t count = 0;
  std::vector<XdmfDataset> datasets;
  /// The connectivity 0..count-1 (name = its path in the file); empty name: the file has none.
  XdmfDataset vertices;
};

/// What the XDMF text of one snapshot says: its HDF5 file (relative to the .xmf), time, grids.
struct XdmfSnapshot {
  std::string hdf5_name;
  double time = 0;  ///< /Header Time (the units of the file's datasets)
  std::vector<XdmfGrid> grids;
};

/// Group of a snapshot that holds one vertex list per species (/XdmfTopology/PartTypeN).
inline constexpr const char* kXdmfTopologyGroup = "XdmfTopology";

/// Path of the sidecar of `snapshot`: the same name with extension ".xmf".
std::filesystem::path xdmf_path(const std::filesystem::path& snapshot);

/// The XDMF description of a snapshot read back from its file: /Header Time, each PartTypeN
/// group with its N-row numeric datasets, and the vertex lists of /XdmfTopology.
XdmfSnapshot read_xdmf_snapshot(const std::filesystem::path& hdf5);

/// XDMF 2 text of a run: a temporal collection holding each snapshot's spatial collection of
/// one Polyvertex grid per species.
std::string xdmf_series_text(const std::vector<XdmfSnapshot>& snapshots);

/// XDMF 2 text of one snapshot: a time series of it alone (so every reader reports its time).
std::string xdmf_text(const XdmfSnapshot& snapshot);

/// The time series of the run that `snapshot` (BASE_NNNN.hdf5) belongs to: BASEs.xmf in the
/// same folder ("snapshots.xmf" for the default basename); nullopt for other names.
std::optional<std::filesystem::path> xdmf_series_path(const std::filesystem::path& snapshot);

/// Rewrites (atomically) the time series of `snapshot`'s run from the files in its folder:
/// every BASE_MMMM.hdf5 with MMMM <= NNNN, in index order. Rebuilding from the files keeps it
/// right across restarts (a rerun's snapshots replace the old ones and later old ones drop
/// out until rewritten). Unreadable files are left out. Does nothing for other names.
/// `written` is what `snapshot` holds (read_xdmf_snapshot), listed whether or not the file is
/// in place yet: `written_at` names where it is until its rename (io::BackgroundCommit; empty:
/// `snapshot`). Other files are read once each and again only when their size or modification
/// time changes.
void update_xdmf_series(const std::filesystem::path& snapshot, const XdmfSnapshot& written,
                        const std::filesystem::path& written_at = {});

}  // namespace banyan::io
