// The tree's multipoles, packed for the run's order (PackedMultipole): entries of
// PackedMultipole::size(order) doubles, contiguous. The walk's interaction lists point at entries
// (packed_view reads them), so a pool must not grow while walks run.
#pragma once

#include <cstddef>
#include <vector>

#include "gravity/multipole.h"

namespace banyan::gravity {

class MultipolePool {
 public:
  /// n zero entries for order p (a zero entry is the multipole of nothing, com at the origin).
  void reset(int order, std::size_t n) {
    order_ = order;
    stride_ = std::size_t(PackedMultipole::size(order));
    const std::size_t values = n * stride_;
    // A vector that must grow allocates the new array before it frees the old: free it first.
    if (data_.capacity() < values || data_.capacity() > 2 * values) std::vector<double>().swap(data_);
    data_.assign(values, 0.0);
  }
  void clear() { data_.clear(); }
  int order() const { return order_; }
  std::size_t stride() const { return stride_; }
  std::size_t size() const { return stride_ ? data_.size() / stride_ : 0; }

  void store(std::size_t i, const Multipole& mp) { pack(mp, order_, data_.data() + i * stride_); }
  void push_back(const Multipole& mp) {
    data_.resize(data_.size() + stride_);
    pack(mp, order_, data_.data() + data_.size() - stride_);
  }
  /// Resizes to n entries (new ones zero).
  void resize(std::size_t n) { data_.resize(n * stride_, 0.0); }
  const double* at(std::size_t i) const { return data_.data() + i * stride_; }
  Multipole load(std::size_t i) const { return unpack(at(i), order_); }

 private:
  int order_ = 1;
  std::size_t stride_ = 0;
  std::vector<double> data_;
};

}  // namespace banyan::gravity
