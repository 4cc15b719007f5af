// Trivially copyable values appended to and taken from byte buffers (messages, checkpoint
// records): one definition for the packers of domain/ and the engine.
#pragma once

#include <cstddef>
#include <cstring>
#include <span>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

namespace banyan {

/// Appends the bytes of `v` to `out`.
template <class T>
void put_bytes(std::vector<std::byte>& out, const T& v) {
  static_assert(std::is_trivially_copyable_v<T>);
  const auto* b = reinterpret_cast<const std::byte*>(&v);
  out.insert(out.end(), b, b + sizeof(T));
}

/// Takes a T from the front of `in` (which then starts after it); std::runtime_error naming
/// `what` when `in` is too short.
template <class T>
T take_bytes(std::span<const std::byte>& in, const char* what) {
  static_assert(std::is_trivially_copyable_v<T>);
  if (in.size() < sizeof(T)) throw std::runtime_error(std::string(what) + " is truncated");
  T v;
  std::memcpy(&v, in.data(), sizeof(T));
  in = in.subspan(sizeof(T));
  return v;
}

}  // namespace banyan
