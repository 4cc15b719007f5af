#include "particles/particle_store.h"

#include <algorithm>
#include <cstring>
#include <stdexcept>

namespace banyan::particles {

ParticleStore::ParticleStore(Species species, std::vector<Field> fields)
    : species_(species), fields_(std::move(fields)) {
  for (Field f : fields_) allocated_[static_cast<std::size_t>(f)] = true;
}

void ParticleStore::resize(std::size_t n) { resize_fields(n, true); }

void ParticleStore::resize_for_overwrite(std::size_t n) { resize_fields(n, false); }

void ParticleStore::resize_fields(std::size_t n, bool zero) {
  for (Field f : fields_) {
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    auto& buf = storage_[static_cast<std::size_t>(f)];
    UninitialisedVector<std::byte> next(n * elem * fi.components);
    const std::size_t keep = std::min(n, size_);
    for (int c = 0; c < fi.components; ++c) {
      if (keep) std::memcpy(next.data() + c * n * elem, buf.data() + c * size_ * elem, keep * elem);
      if (zero && n > keep) std::memset(next.data() + (c * n + keep) * elem, 0, (n - keep) * elem);
    }
    buf.swap(next);
  }
  size_ = n;
}

std::span<std::byte> ParticleStore::bytes(Field f) {
  auto& b = storage_[static_cast<std::size_t>(f)];
  return {b.data(), b.size()};
}

std::span<const std::byte> ParticleStore::bytes(Field f) const {
  const auto& b = storage_[static_cast<std::size_t>(f)];
  return {b.data(), b.size()};
}

namespace {
/// dst[i] = src[order[i]] for elements of `elem` bytes (fixed-size copies for the common
/// sizes, which the compiler turns into single moves).
template <std::size_t Elem>
void gather_fixed(std::byte* dst, const std::byte* src, std::span<const std::size_t> order) {
  for (std::size_t i = 0; i < order.size(); ++i) std::memcpy(dst + i * Elem, src + order[i] * Elem, Elem);
}
}  // namespace

void gather(std::byte* dst, const std::byte* src, std::span<const std::size_t> order, std::size_t elem) {
  if (elem == 8) return gather_fixed<8>(dst, src, order);
  if (elem == 4) return gather_fixed<4>(dst, src, order);
  if (elem == 1) return gather_fixed<1>(dst, src, order);
  for (std::size_t i = 0; i < order.size(); ++i) std::memcpy(dst + i * elem, src + order[i] * elem, elem);
}

void ParticleStore::permute(std::span<const std::size_t> order, const ParallelFor& parallel) {
  assert(order.size() == size_);
  if (size_ == 0) return;
  // One scratch buffer of the largest component serves every field, one component at a time
  // (gather into it, copy back), each step in blocks of rows on `parallel`'s workers: a fresh
  // zeroed buffer per field made the page faults of touching new memory most of a rebuild, and
  // a whole field's buffer (3 doubles a particle) was the peak of a gravity-only run's memory.
  std::size_t largest = 0;
  for (Field f : fields_) largest = std::max(largest, size_ * size_of(info(f).type));
  UninitialisedVector<std::byte> scratch(largest);
  constexpr std::size_t kRows = 16384;
  for (Field f : fields_) {
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    auto& buf = storage_[static_cast<std::size_t>(f)];
    for (int c = 0; c < fi.components; ++c) {
      std::byte* component = buf.data() + c * size_ * elem;
      parallel.blocks(size_, kRows, [&](std::size_t first, std::size_t last, int) {
        gather(scratch.data() + first * elem, component, order.subspan(first, last - first), elem);
      });
      parallel.blocks(size_, kRows, [&](std::size_t first, std::size_t last, int) {
        std::memcpy(component + first * elem, scratch.data() + first * elem, (last - first) * elem);
      });
    }
  }
}

namespace {
/// dst[i] = (order[i] < kept.size() ? a[kept[order[i]]] : b[order[i] - kept.size()]).
template <std::size_t Elem>
void gather_joined_fixed(std::byte* dst, const std::byte* a, std::span<const std::size_t> kept, const std::byte* b,
                         std::span<const std::size_t> order) {
  const std::size_t k = kept.size();
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t j = order[i];
    std::memcpy(dst + i * Elem, j < k ? a + kept[j] * Elem : b + (j - k) * Elem, Elem);
  }
}
void gather_joined(std::byte* dst, const std::byte* a, std::span<const std::size_t> kept, const std::byte* b,
                   std::span<const std::size_t> order, std::size_t elem) {
  if (elem == 8) return gather_joined_fixed<8>(dst, a, kept, b, order);
  if (elem == 4) return gather_joined_fixed<4>(dst, a, kept, b, order);
  if (elem == 1) return gather_joined_fixed<1>(dst, a, kept, b, order);
  const std::size_t k = kept.size();
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t j = order[i];
    std::memcpy(dst + i * elem, j < k ? a + kept[j] * elem : b + (j - k) * elem, elem);
  }
}
}  // namespace

void ParticleStore::gather_from(std::span<const std::size_t> kept, const ParticleStore& arrivals,
                                std::span<const std::size_t> order, const ParallelFor& parallel) {
  if (arrivals.fields_ != fields_)
    throw std::invalid_argument("ParticleStore::gather_from: the arrivals' fields differ");
  const std::size_t n = order.size(), m = arrivals.size_;
  for (std::size_t i : kept)
    if (i >= size_) throw std::invalid_argument("ParticleStore::gather_from: a kept row past the store's end");
  constexpr std::size_t kRows = 16384;
  for (Field f : fields_) {
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    auto& buf = storage_[static_cast<std::size_t>(f)];
    const auto& from = arrivals.storage_[static_cast<std::size_t>(f)];
    // The field's new array replaces the old one at once: the two stores and one field at most.
    UninitialisedVector<std::byte> next(n * elem * std::size_t(fi.components));
    for (int c = 0; c < fi.components; ++c) {
      const std::byte* a = buf.data() + std::size_t(c) * size_ * elem;
      const std::byte* b = from.data() + std::size_t(c) * m * elem;
      std::byte* out = next.data() + std::size_t(c) * n * elem;
      parallel.blocks(n, kRows, [&](std::size_t first, std::size_t last, int) {
        gather_joined(out + first * elem, a, kept, b, order.subspan(first, last - first), elem);
      });
    }
    buf.swap(next);
  }
  size_ = n;
}

ParticleStore ParticleStore::joined(std::span<const Field> fields, std::span<const std::size_t> kept,
                                    const ParticleStore& arrivals) const {
  std::vector<Field> wanted;
  for (Field f : fields)
    if (has(f)) wanted.push_back(f);
  ParticleStore out(species_, wanted);
  const std::size_t k = kept.size(), m = arrivals.size_, n = k + m;
  out.size_ = n;
  for (Field f : wanted) {
    if (!arrivals.has(f)) throw std::invalid_argument("ParticleStore::joined: the arrivals lack a field");
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    auto& to = out.storage_[static_cast<std::size_t>(f)];
    to = UninitialisedVector<std::byte>(n * elem * std::size_t(fi.components));
    const auto& a = storage_[static_cast<std::size_t>(f)];
    const auto& b = arrivals.storage_[static_cast<std::size_t>(f)];
    for (int c = 0; c < fi.components; ++c) {
      gather(to.data() + std::size_t(c) * n * elem, a.data() + std::size_t(c) * size_ * elem, kept, elem);
      if (m) std::memcpy(to.data() + (std::size_t(c) * n + k) * elem, b.data() + std::size_t(c) * m * elem, m * elem);
    }
  }
  return out;
}

ParticleStore ParticleStore::subset(std::span<const std::size_t> order) const {
  ParticleStore out(species_, fields_);
  const std::size_t n = order.size();
  out.size_ = n;
  for (Field f : fields_) {
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    const auto& from = storage_[static_cast<std::size_t>(f)];
    auto& to = out.storage_[static_cast<std::size_t>(f)];
    to = UninitialisedVector<std::byte>(n * elem * fi.components);
    for (int c = 0; c < fi.components; ++c) gather(to.data() + c * n * elem, from.data() + c * size_ * elem, order, elem);
  }
  return out;
}

void ParticleStore::append(const ParticleStore& other) {
  if (other.fields_ != fields_) throw std::invalid_argument("ParticleStore::append: the stores' fields differ");
  const std::size_t n = size_, m = other.size_;
  if (m == 0) return;
  resize(n + m);
  for (Field f : fields_) {
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    for (int c = 0; c < fi.components; ++c)
      std::memcpy(storage_[static_cast<std::size_t>(f)].data() + (c * size_ + n) * elem,
                  other.storage_[static_cast<std::size_t>(f)].data() + c * m * elem, m * elem);
  }
}

void ParticleStore::append_from(const ParticleStore& other, std::size_t i) {
  const std::size_t n = size_;
  resize(n + 1);
  for (Field f : fields_) {
    if (!other.has(f)) continue;
    const auto& fi = info(f);
    const std::size_t elem = size_of(fi.type);
    for (int c = 0; c < fi.components; ++c)
      std::memcpy(storage_[static_cast<std::size_t>(f)].data() + (c * size_ + n) * elem,
                  other.storage_[static_cast<std::size_t>(f)].data() + (c * other.size_ + i) * elem, elem);
  }
}

std::size_t ParticleStore::bytes_per_particle() const {
  std::size_t b = 0;
  for (Field f : fields_) b += size_of(info(f).type) * info(f).components;
  return b;
}

Particles Particles::for_modules(const scene::ModuleSet& modules) {
  Particles p;
  p.species[0] = ParticleStore(Species::gas, fields_for(Species::gas, modules));
  p.species[1] = ParticleStore(Species::collisionless, fields_for(Species::collisionless, modules));
  return p;
}

RowPieces row_pieces(const std::vector<std::pair<std::size_t, std::size_t>>& ranges, std::size_t rows) {
  RowPieces out;
  std::size_t total = 0;
  for (auto [first, last] : ranges)
    for (std::size_t i = first; i < last; i += rows) {
      out.pieces.push_back({i, std::min(last, i + rows)});
      total += std::min(last, i + rows) - i;
    }
  if (total) out.grain = std::max<std::size_t>(1, rows * out.pieces.size() / total);
  return out;
}

}  // namespace banyan::particles
