#include "io/hdf5_file.h"

#include <cstdint>
#include <stdexcept>
#include <system_error>

#include "base/error.h"

namespace banyan::io {
namespace {

/// Stops HDF5 printing its error stack to stderr: failures become exceptions instead.
void silence_hdf5_errors() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

herr_t collect_error(unsigned depth, const H5E_error2_t* error, void* data) {
  auto* out = static_cast<std::string*>(data);
  if (depth < 4 && error->desc && *error->desc) {
    if (!out->empty()) *out += "; ";
    *out += error->desc;
  }
  return 0;
}

/// The innermost messages of HDF5's error stack, which is then cleared.
std::string take_error_stack() {
  std::string out;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_UPWARD, collect_error, &out);
  H5Eclear2(H5E_DEFAULT);
  return out;
}

/// Throws the exception type the context asks for, with HDF5's messages appended.
[[noreturn]] void raise(const H5Context& context, const std::string& where_what) {
  std::string msg = context.file.string() + ": " + where_what;
  if (auto stack = take_error_stack(); !stack.empty()) msg += " (HDF5: " + stack + ")";
  if (context.input) throw InputError(msg);
  throw std::runtime_error(msg);
}

/// Property list for new objects that does not record times, so equal data gives equal files.
H5Id untimed_creation_list(hid_t cls) {
  H5Id plist(H5Pcreate(cls), H5Pclose);
  if (plist.valid()) H5Pset_obj_track_times(plist.get(), false);
  return plist;
}

}  // namespace

template <>
hid_t h5_native_type<double>() {
  return H5T_NATIVE_DOUBLE;
}
template <>
hid_t h5_native_type<float>() {
  return H5T_NATIVE_FLOAT;
}
template <>
hid_t h5_native_type<std::int8_t>() {
  return H5T_NATIVE_INT8;
}
template <>
hid_t h5_native_type<std::uint8_t>() {
  return H5T_NATIVE_UINT8;
}
template <>
hid_t h5_native_type<std::int32_t>() {
  return H5T_NATIVE_INT32;
}
template <>
hid_t h5_native_type<std::uint32_t>() {
  return H5T_NATIVE_UINT32;
}
template <>
hid_t h5_native_type<std::int64_t>() {
  return H5T_NATIVE_INT64;
}
template <>
hid_t h5_native_type<std::uint64_t>() {
  return H5T_NATIVE_UINT64;
}

// ---------------------------------------------------------------------------------------------
// H5Id

H5Id& H5Id::operator=(H5Id&& other) noexcept {
  if (this != &other) {
    reset();
    id_ = other.id_;
    close_ = other.close_;
    other.id_ = H5I_INVALID_HID;
  }
  return *this;
}

herr_t H5Id::reset() {
  herr_t status = 0;
  if (valid() && close_) status = close_(id_);
  id_ = H5I_INVALID_HID;
  return status;
}

// ---------------------------------------------------------------------------------------------
// H5Object

void H5Object::fail(const std::string& what) const {
  raise(*context_, path_ == "/" ? what : path_ + ": " + what);
}

std::string H5Object::child_path(std::string_view name) const {
  return (path_ == "/" ? "/" : path_ + "/") + std::string(name);
}

bool H5Object::has_attribute(std::string_view name) const {
  const htri_t exists = H5Aexists(id(), std::string(name).c_str());
  check(exists, "cannot look up attribute '" + std::string(name) + "'");
  return exists > 0;
}

std::size_t H5Object::attribute_size(std::string_view name) const {
  if (!has_attribute(name)) fail("missing attribute '" + std::string(name) + "'");
  H5Id attr(H5Aopen(id(), std::string(name).c_str(), H5P_DEFAULT), H5Aclose);
  check(attr.get(), "cannot open attribute '" + std::string(name) + "'");
  H5Id space(H5Aget_space(attr.get()), H5Sclose);
  const hssize_t n = H5Sget_simple_extent_npoints(space.get());
  check(n, "cannot get the size of attribute '" + std::string(name) + "'");
  return static_cast<std::size_t>(n);
}

void H5Object::read_attribute_raw(std::string_view name, hid_t mem_type, void* out) const {
  H5Id attr(H5Aopen(id(), std::string(name).c_str(), H5P_DEFAULT), H5Aclose);
  check(attr.get(), "cannot open attribute '" + std::string(name) + "'");
  H5Id type(H5Aget_type(attr.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) fail("attribute '" + std::string(name) + "' is not numeric");
  check(H5Aread(attr.get(), mem_type, out), "cannot read attribute '" + std::string(name) + "'");
}

std::string H5Object::read_string_attribute(std::string_view name) const {
  const std::string key(name);
  if (!has_attribute(name)) fail("missing attribute '" + key + "'");
  H5Id attr(H5Aopen(id(), key.c_str(), H5P_DEFAULT), H5Aclose);
  check(attr.get(), "cannot open attribute '" + key + "'");
  H5Id type(H5Aget_type(attr.get()), H5Tclose);
  if (H5Tget_class(type.get()) != H5T_STRING) fail("attribute '" + key + "' is not a string");
  if (H5Tis_variable_str(type.get()) > 0) {
    H5Id mem(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(mem.get(), H5T_VARIABLE);
    char* text = nullptr;
    check(H5Aread(attr.get(), mem.get(), &text), "cannot read attribute '" + key + "'");
    std::string out = text ? text : "";
    H5free_memory(text);
    return out;
  }
  std::string buffer(H5Tget_size(type.get()), '\0');
  check(H5Aread(attr.get(), type.get(), buffer.data()), "cannot read attribute '" + key + "'");
  return buffer.substr(0, buffer.find('\0'));
}

void H5Object::write_attribute_raw(std::string_view name, hid_t mem_type, std::vector<hsize_t> dims,
                                   const void* data) {
  const std::string key(name);
  if (has_attribute(name)) check(H5Adelete(id(), key.c_str()), "cannot replace attribute '" + key + "'");
  H5Id space(dims.empty() ? H5Screate(H5S_SCALAR) : H5Screate_simple(int(dims.size()), dims.data(), nullptr),
             H5Sclose);
  check(space.get(), "cannot make the dataspace of attribute '" + key + "'");
  H5Id attr(H5Acreate2(id(), key.c_str(), mem_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(attr.get(), "cannot create attribute '" + key + "'");
  check(H5Awrite(attr.get(), mem_type, data), "cannot write attribute '" + key + "'");
}

void H5Object::write_attribute(std::string_view name, std::string_view text) {
  H5Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  check(H5Tset_size(type.get(), text.size() + 1), "cannot make a string type");
  check(H5Tset_strpad(type.get(), H5T_STR_NULLTERM), "cannot make a string type");
  const std::string buffer(text);  // null-terminated
  write_attribute_raw(name, type.get(), {}, buffer.c_str());
}

// ---------------------------------------------------------------------------------------------
// H5Dataset

std::vector<hsize_t> H5Dataset::shape() const {
  H5Id space(H5Dget_space(id()), H5Sclose);
  check(space.get(), "cannot get the dataspace");
  const int rank = H5Sget_simple_extent_ndims(space.get());
  check(rank, "cannot get the rank");
  std::vector<hsize_t> dims(rank);
  if (rank > 0) check(H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr), "cannot get the shape");
  return dims;
}

H5Class H5Dataset::element_class() const {
  H5Id type(H5Dget_type(id()), H5Tclose);
  check(type.get(), "cannot get the element type");
  switch (H5Tget_class(type.get())) {
    case H5T_INTEGER:
      return H5Class::integer;
    case H5T_FLOAT:
      return H5Class::floating;
    case H5T_STRING:
      return H5Class::string;
    default:
      return H5Class::other;
  }
}

bool H5Dataset::is_signed() const {
  H5Id type(H5Dget_type(id()), H5Tclose);
  check(type.get(), "cannot get the element type");
  return H5Tget_class(type.get()) == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_2;
}

std::size_t H5Dataset::element_size() const {
  H5Id type(H5Dget_type(id()), H5Tclose);
  check(type.get(), "cannot get the element type");
  return H5Tget_size(type.get());
}

void H5Dataset::transfer_rows(hsize_t first, hsize_t count, hid_t mem_type, void* out, const void* in) const {
  const RowBlock block{first, count};
  transfer_blocks(std::span<const RowBlock>(&block, 1), mem_type, out, in);
}

void H5Dataset::transfer_blocks(std::span<const RowBlock> blocks, hid_t mem_type, void* out,
                                const void* in) const {
  const bool collective = context_->comm != MPI_COMM_NULL;
  hsize_t rows = 0;
  for (const RowBlock& b : blocks) rows += b.count;
  if (rows == 0 && !collective) return;
  const auto dims = shape();
  if (dims.empty()) fail("is a scalar, expected rows");
  std::vector<hsize_t> start(dims.size(), 0), block = dims;
  H5Id file_space(H5Dget_space(id()), H5Sclose);
  H5S_seloper_t op = H5S_SELECT_SET;
  hsize_t end = 0;  // one past the last row selected so far
  for (const RowBlock& b : blocks) {
    if (b.count == 0) continue;
    if (b.first + b.count > dims[0] || b.first + b.count < b.first)
      fail("rows " + std::to_string(b.first) + ".." + std::to_string(b.first + b.count) + " out of range (" +
           std::to_string(dims[0]) + " rows)");
    if (op == H5S_SELECT_OR && b.first < end)
      fail("row blocks out of order: rows " + std::to_string(b.first) + ".." +
           std::to_string(b.first + b.count) + " after rows up to " + std::to_string(end));
    start[0] = b.first;
    block[0] = b.count;
    check(H5Sselect_hyperslab(file_space.get(), op, start.data(), nullptr, block.data(), nullptr),
          "cannot select rows");
    op = H5S_SELECT_OR;
    end = b.first + b.count;
  }
  if (rows == 0) check(H5Sselect_none(file_space.get()), "cannot select no rows");
  block[0] = rows;
  H5Id mem_space(H5Screate_simple(int(block.size()), block.data(), nullptr), H5Sclose);
  check(mem_space.get(), "cannot make a memory dataspace");
  H5Id transfer;
  if (collective) {
    transfer = H5Id(H5Pcreate(H5P_DATASET_XFER), H5Pclose);
    check(transfer.get(), "cannot make a transfer property list");
    check(H5Pset_dxpl_mpio(transfer.get(), H5FD_MPIO_COLLECTIVE), "cannot ask for collective transfers");
  }
  const hid_t xfer = collective ? transfer.get() : H5P_DEFAULT;
  // A rank without rows passes a valid address all the same (HDF5 refuses a null buffer).
  std::uint64_t nothing = 0;
  const herr_t status =
      out ? H5Dread(id(), mem_type, mem_space.get(), file_space.get(), xfer, rows ? out : &nothing)
          : H5Dwrite(id(), mem_type, mem_space.get(), file_space.get(), xfer, rows ? in : &nothing);
  if (!collective) return check(status, out ? "cannot read" : "cannot write");
  // Every rank learns whether some rank failed, so that all leave the collective sequence together.
  const int mine = status >= 0;
  int all = 0;
  MPI_Allreduce(&mine, &all, 1, MPI_INT, MPI_LAND, context_->comm);
  if (!mine) fail(out ? "cannot read" : "cannot write");
  if (!all) fail(std::string(out ? "cannot read" : "cannot write") + ": the transfer failed on another rank");
}

// ---------------------------------------------------------------------------------------------
// H5Group

bool H5Group::has(std::string_view name) const {
  const htri_t exists = H5Lexists(id(), std::string(name).c_str(), H5P_DEFAULT);
  check(exists, "cannot look up '" + std::string(name) + "'");
  return exists > 0;
}

std::vector<std::string> H5Group::links() const {
  H5G_info_t info;
  check(H5Gget_info(id(), &info), "cannot list the group");
  std::vector<std::string> out;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    const ssize_t size =
        H5Lget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, nullptr, 0, H5P_DEFAULT);
    check(size, "cannot get a link name");
    std::string name(std::size_t(size) + 1, '\0');
    check(H5Lget_name_by_idx(id(), ".", H5_INDEX_NAME, H5_ITER_INC, i, name.data(), name.size(), H5P_DEFAULT),
          "cannot get a link name");
    name.resize(std::size_t(size));
    out.push_back(std::move(name));
  }
  return out;
}

bool H5Group::is_dataset(std::string_view name) const {
  H5Id object(H5Oopen(id(), std::string(name).c_str(), H5P_DEFAULT), H5Oclose);
  check(object.get(), "cannot open '" + std::string(name) + "'");
  return H5Iget_type(object.get()) == H5I_DATASET;
}

H5Group H5Group::open_group(std::string_view name) const {
  H5Id group(H5Gopen2(id(), std::string(name).c_str(), H5P_DEFAULT), H5Gclose);
  check(group.get(), "cannot open group '" + std::string(name) + "'");
  return H5Group(std::move(group), context_, child_path(name));
}

H5Group H5Group::create_group(std::string_view name) {
  H5Id plist = untimed_creation_list(H5P_GROUP_CREATE);
  H5Id group(H5Gcreate2(id(), std::string(name).c_str(), H5P_DEFAULT, plist.get(), H5P_DEFAULT), H5Gclose);
  check(group.get(), "cannot create group '" + std::string(name) + "'");
  return H5Group(std::move(group), context_, child_path(name));
}

H5Dataset H5Group::open_dataset(std::string_view name) const {
  H5Id dataset(H5Dopen2(id(), std::string(name).c_str(), H5P_DEFAULT), H5Dclose);
  if (!dataset.valid()) raise(*context_, child_path(name) + ": cannot open dataset");
  return H5Dataset(std::move(dataset), context_, child_path(name));
}

H5Dataset H5Group::create_dataset_raw(std::string_view name, hid_t type, const std::vector<hsize_t>& dims) {
  H5Id space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
  check(space.get(), "cannot make the dataspace of '" + std::string(name) + "'");
  H5Id plist = untimed_creation_list(H5P_DATASET_CREATE);
  H5Id dataset(
      H5Dcreate2(id(), std::string(name).c_str(), type, space.get(), H5P_DEFAULT, plist.get(), H5P_DEFAULT),
      H5Dclose);
  if (!dataset.valid()) raise(*context_, child_path(name) + ": cannot create dataset");
  return H5Dataset(std::move(dataset), context_, child_path(name));
}

void H5Group::fail_child(std::string_view name, const std::string& what) const {
  raise(*context_, child_path(name) + ": " + what);
}

void H5Group::remove(std::string_view name) {
  check(H5Ldelete(id(), std::string(name).c_str(), H5P_DEFAULT), "cannot remove '" + std::string(name) + "'");
}

// ---------------------------------------------------------------------------------------------
// H5File

H5File H5File::open_mode(const std::filesystem::path& file, unsigned flags, bool input) {
  silence_hdf5_errors();
  auto context = std::make_shared<const H5Context>(H5Context{file, input});
  std::error_code ec;
  if (!std::filesystem::exists(file, ec)) raise(*context, "no such file");
  if (!std::filesystem::is_regular_file(file, ec)) raise(*context, "not a regular file");
  if (H5Fis_hdf5(file.c_str()) <= 0) raise(*context, "not an HDF5 file");
  H5Id id(H5Fopen(file.c_str(), flags, H5P_DEFAULT), H5Fclose);
  if (!id.valid()) raise(*context, "cannot open the file");
  return H5File(std::move(id), std::move(context));
}

H5File H5File::open(const std::filesystem::path& file) { return open_mode(file, H5F_ACC_RDONLY, true); }

H5File H5File::open_rw(const std::filesystem::path& file) { return open_mode(file, H5F_ACC_RDWR, false); }

H5File H5File::create(const std::filesystem::path& file) {
  silence_hdf5_errors();
  auto context = std::make_shared<const H5Context>(H5Context{file, false});
  H5Id id(H5Fcreate(file.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  if (!id.valid()) raise(*context, "cannot create the file");
  return H5File(std::move(id), std::move(context));
}

H5File H5File::create_parallel(const std::filesystem::path& file, MPI_Comm comm) {
  silence_hdf5_errors();
  auto context = std::make_shared<const H5Context>(H5Context{file, false, comm});
  H5Id access(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!access.valid() || H5Pset_fapl_mpio(access.get(), comm, MPI_INFO_NULL) < 0)
    raise(*context, "cannot set up the MPI-IO driver");
  H5Id id(H5Fcreate(file.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, access.get()), H5Fclose);
  if (!id.valid()) raise(*context, "cannot create the file (MPI-IO)");
  return H5File(std::move(id), std::move(context));
}

void H5File::close() {
  if (!id_.valid()) return;
  check(H5Fflush(id(), H5F_SCOPE_LOCAL), "cannot flush the file");
  check(id_.reset(), "cannot close the file");
}

}  // namespace banyan::io
