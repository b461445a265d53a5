// FNV-1a 64-bit hashes: the integrity checks of the kNN blob and the database's feature matrices
// (they guard against corruption and mix-ups, not against forged files).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace fingersynth {

inline constexpr uint64_t kFnvOffsetBasis = 14695981039346656037ull;

inline uint64_t Fnv1a(const void* bytes, size_t size, uint64_t h = kFnvOffsetBasis) {
  const auto* p = static_cast<const unsigned char*>(bytes);
  for (size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

// Hash of a row-major float matrix: the row count (uint64), the dimension (uint32), then the
// float bytes (native little-endian).
inline uint64_t HashFloatMatrix(const std::vector<float>& data, int64_t rows, int64_t dim) {
  const uint64_t r = static_cast<uint64_t>(rows);
  const uint32_t d = static_cast<uint32_t>(dim);
  uint64_t h = Fnv1a(&r, sizeof(r));
  h = Fnv1a(&d, sizeof(d), h);
  return Fnv1a(data.data(), data.size() * sizeof(float), h);
}

// 16 lowercase hex digits.
std::string HexHash(uint64_t h);

}  // namespace fingersynth
