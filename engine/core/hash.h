#pragma once
// 64-bit hashing for cache keys (the reference cache, the bake cache) and counter-based random
// numbers: not cryptographic.
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace sgb {

// SplitMix64's step and finalizer (Steele, Lea and Flood 2014): a bijective 64-bit mix.
constexpr uint64_t mix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// The bytes 8 at a time through mix64, then the tail and its length.
inline uint64_t hash_bytes(const void* data, size_t size, uint64_t seed = 0) {
  const auto* bytes = static_cast<const unsigned char*>(data);
  uint64_t h = mix64(seed ^ (uint64_t(size) * 0x9E3779B97F4A7C15ull));
  size_t i = 0;
  for (; i + 8 <= size; i += 8) {
    uint64_t v;
    std::memcpy(&v, bytes + i, 8);
    h = mix64(h ^ v);
  }
  uint64_t tail = 0;
  if (size > i) std::memcpy(&tail, bytes + i, size - i);
  return mix64(h ^ tail ^ (uint64_t(size - i) << 56));
}

}  // namespace sgb
