// A small RAII layer over the HDF5 C API: files, groups, datasets and attributes as move-only
// handles, typed read/write helpers, and HDF5's error stack turned into exceptions that name the
// file and the object. Files opened for reading are input: their failures throw InputError.
// A file created with create_parallel() uses HDF5's MPI-IO driver: every call on it is then
// collective over the file's communicator (all ranks, same order, same arguments), except the
// rows each rank selects in write_row_blocks().
#pragma once

#include <hdf5.h>
#include <mpi.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace banyan::io {

/// Owns one HDF5 identifier and releases it with the matching H5?close function.
class H5Id {
 public:
  using Closer = herr_t (*)(hid_t);
  H5Id() = default;
  H5Id(hid_t id, Closer close) : id_(id), close_(close) {}
  H5Id(H5Id&& other) noexcept : id_(other.id_), close_(other.close_) { other.id_ = H5I_INVALID_HID; }
  H5Id& operator=(H5Id&& other) noexcept;
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  ~H5Id() { reset(); }

  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }
  /// Closes the identifier now; returns the close function's status (negative on failure).
  herr_t reset();

 private:
  hid_t id_ = H5I_INVALID_HID;
  Closer close_ = nullptr;
};

/// The HDF5 memory type of a C++ scalar type.
template <class T>
hid_t h5_native_type();

/// The element class of a dataset or attribute as stored in the file.
enum class H5Class { integer, floating, string, other };

/// What failures report: the file, and whether it is input (InputError) or output; and, for a
/// file opened with the MPI-IO driver, its communicator (raw data transfers are collective).
struct H5Context {
  std::filesystem::path file;
  bool input = false;
  MPI_Comm comm = MPI_COMM_NULL;
};

/// Rows [first, first + count) of a dataset.
struct RowBlock {
  hsize_t first = 0, count = 0;
};

/// Any object with attributes: file (root group), group or dataset.
class H5Object {
 public:
  /// Path of the object inside the file, e.g. "/PartType0/Coordinates".
  const std::string& path() const { return path_; }
  const std::filesystem::path& file() const { return context_->file; }
  hid_t id() const { return id_.get(); }

  bool has_attribute(std::string_view name) const;
  /// Every element of a numeric attribute (scalar or array), converted to T by HDF5.
  template <class T>
  std::vector<T> read_attribute(std::string_view name) const {
    std::vector<T> out(attribute_size(name));
    read_attribute_raw(name, h5_native_type<T>(), out.data());
    return out;
  }
  /// A string attribute (fixed or variable length).
  std::string read_string_attribute(std::string_view name) const;
  /// Writes (or replaces) a scalar attribute.
  template <class T>
  void write_attribute(std::string_view name, const T& value) {
    write_attribute_raw(name, h5_native_type<T>(), {}, &value);
  }
  /// Writes (or replaces) a one-dimensional array attribute.
  template <class T>
  void write_array_attribute(std::string_view name, std::span<const T> values) {
    write_attribute_raw(name, h5_native_type<T>(), {values.size()}, values.data());
  }
  /// Writes (or replaces) a fixed-length, null-terminated ASCII string attribute.
  void write_attribute(std::string_view name, std::string_view text);
  void write_attribute(std::string_view name, const char* text) {
    write_attribute(name, std::string_view(text));
  }
  void write_attribute(std::string_view name, const std::string& text) {
    write_attribute(name, std::string_view(text));
  }

  /// Throws InputError (input files) or std::runtime_error: "FILE: PATH: what (HDF5: stack)".
  [[noreturn]] void fail(const std::string& what) const;

 protected:
  H5Object(H5Id id, std::shared_ptr<const H5Context> context, std::string path)
      : id_(std::move(id)), context_(std::move(context)), path_(std::move(path)) {}
  /// Fails with `what` when an HDF5 call returned a negative status or identifier.
  void check(long long status, std::string_view what) const {
    if (status < 0) fail(std::string(what));
  }
  std::string child_path(std::string_view name) const;
  std::size_t attribute_size(std::string_view name) const;
  void read_attribute_raw(std::string_view name, hid_t mem_type, void* out) const;
  void write_attribute_raw(std::string_view name, hid_t mem_type, std::vector<hsize_t> dims,
                           const void* data);

  H5Id id_;
  std::shared_ptr<const H5Context> context_;
  std::string path_;
};

/// A dataset: shape, element class, and reads/writes of whole rows (the first dimension).
class H5Dataset : public H5Object {
 public:
  std::vector<hsize_t> shape() const;
  H5Class element_class() const;
  /// True for signed integer elements.
  bool is_signed() const;
  /// Bytes of one element as stored in the file.
  std::size_t element_size() const;

  /// Reads rows [first, first + count) into `out` (row-major), converting to T.
  template <class T>
  void read_rows(hsize_t first, hsize_t count, T* out) const {
    transfer_rows(first, count, h5_native_type<T>(), out, nullptr);
  }
  /// Writes rows [first, first + count) from `in` (row-major).
  template <class T>
  void write_rows(hsize_t first, hsize_t count, const T* in) {
    transfer_rows(first, count, h5_native_type<T>(), nullptr, in);
  }
  /// Writes the union of `blocks` (increasing, not overlapping) from `in`, which holds their
  /// rows one after the other (row-major). In a parallel file this is one collective write
  /// (H5FD_MPIO_COLLECTIVE): every rank calls it, each with its own blocks (none: it selects
  /// nothing), and a failure on any rank throws on every rank.
  template <class T>
  void write_row_blocks(std::span<const RowBlock> blocks, const T* in) {
    transfer_blocks(blocks, h5_native_type<T>(), nullptr, in);
  }
  /// Every element, row-major, converted to T.
  template <class T>
  std::vector<T> read_all() const {
    const auto dims = shape();
    std::size_t n = 1;
    for (hsize_t d : dims) n *= d;
    std::vector<T> out(n);
    if (!dims.empty() && n > 0) read_rows(0, dims[0], out.data());
    return out;
  }

 private:
  friend class H5Group;
  H5Dataset(H5Id id, std::shared_ptr<const H5Context> context, std::string path)
      : H5Object(std::move(id), std::move(context), std::move(path)) {}
  void transfer_rows(hsize_t first, hsize_t count, hid_t mem_type, void* out, const void* in) const;
  void transfer_blocks(std::span<const RowBlock> blocks, hid_t mem_type, void* out, const void* in) const;
};

/// A group (or a file's root group): links to groups and datasets.
class H5Group : public H5Object {
 public:
  /// True when `name` (one path component) is a link in this group.
  bool has(std::string_view name) const;
  /// Names of the links in this group, in name order.
  std::vector<std::string> links() const;
  /// True when link `name` of this group is a dataset.
  bool is_dataset(std::string_view name) const;
  H5Group open_group(std::string_view name) const;
  H5Group create_group(std::string_view name);
  H5Dataset open_dataset(std::string_view name) const;
  /// New dataset of T elements with the given shape (contiguous layout).
  template <class T>
  H5Dataset create_dataset(std::string_view name, const std::vector<hsize_t>& dims) {
    return create_dataset_raw(name, h5_native_type<T>(), dims);
  }
  /// Unlinks `name` (tests use it to build broken files).
  void remove(std::string_view name);
  /// Like fail(), naming the child object `name` (which need not exist).
  [[noreturn]] void fail_child(std::string_view name, const std::string& what) const;

 protected:
  H5Group(H5Id id, std::shared_ptr<const H5Context> context, std::string path)
      : H5Object(std::move(id), std::move(context), std::move(path)) {}
  H5Dataset create_dataset_raw(std::string_view name, hid_t type, const std::vector<hsize_t>& dims);
};

/// An open HDF5 file; as a group it is the root "/".
class H5File : public H5Group {
 public:
  /// Opens an existing file read-only; failures (missing, not HDF5, ...) throw InputError.
  static H5File open(const std::filesystem::path& file);
  /// Opens an existing file for modification (tests); failures throw std::runtime_error.
  static H5File open_rw(const std::filesystem::path& file);
  /// Creates (truncates) a file; failures throw std::runtime_error.
  static H5File create(const std::filesystem::path& file);
  /// Creates (truncates) a file with the MPI-IO driver (H5Pset_fapl_mpio), collectively over
  /// `comm`, which must outlive the file; failures throw std::runtime_error on every rank.
  static H5File create_parallel(const std::filesystem::path& file, MPI_Comm comm);
  /// True for a file of create_parallel().
  bool parallel() const { return context_->comm != MPI_COMM_NULL; }
  /// Flushes and closes the file, reporting failures (the destructor cannot).
  void close();

 private:
  H5File(H5Id id, std::shared_ptr<const H5Context> context)
      : H5Group(std::move(id), std::move(context), "/") {}
  static H5File open_mode(const std::filesystem::path& file, unsigned flags, bool input);
};

}  // namespace banyan::io
