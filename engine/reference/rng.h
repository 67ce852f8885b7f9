#pragma once
// Counter-based random numbers for the reference tracer: sample s of pixel p under seed S always
// draws the same stream, whatever thread renders it and however the samples are split into
// progressive passes. That is what makes renders bit-identical and a snapshot at N samples equal
// to a render of N samples.
#include <cstdint>

#include "core/hash.h"

namespace sgb::reference {

// PCG32 (O'Neill 2014, XSH-RR output): 64-bit LCG state, 32-bit outputs.
class Rng {
 public:
  Rng(uint64_t seed, uint64_t stream_a, uint64_t stream_b) {
    const uint64_t init = mix64(seed ^ mix64(stream_a ^ mix64(stream_b + 0x632BE59BD9B4E019ull)));
    increment_ = (mix64(init + 1) << 1) | 1u;
    state_ = 0;
    next_u32();
    state_ += init;
    next_u32();
  }

  uint32_t next_u32() {
    const uint64_t old = state_;
    state_ = old * 6364136223846793005ull + increment_;
    const uint32_t xorshifted = uint32_t(((old >> 18) ^ old) >> 27);
    const uint32_t rot = uint32_t(old >> 59);
    return (xorshifted >> rot) | (xorshifted << ((32 - rot) & 31));
  }

  // Uniform in [0, 1): 53 random bits.
  double next() {
    const uint64_t hi = next_u32() >> 6;  // 26 bits
    const uint64_t lo = next_u32() >> 5;  // 27 bits
    return double((hi << 27) | lo) * (1.0 / 9007199254740992.0);
  }

 private:
  uint64_t state_ = 0;
  uint64_t increment_ = 1;
};

}  // namespace sgb::reference
