#pragma once
// The seeded random number generator every stochastic part of tandem takes from its caller.

#include <cstdint>
#include <random>

namespace tandem {

/// Seeded generator with portable uniform and normal draws (the same numbers on every standard
/// library, unlike std::normal_distribution).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}

  /// Uniform in [0, 1) with 53 random bits.
  double uniform();
  /// Standard normal (Marsaglia's polar method).
  double normal();
  /// Uniform integer in [0, n); throws ConfigError for n = 0.
  std::uint64_t below(std::uint64_t n);
  /// True with chance `p`. Draws nothing when p <= 0, so that an optional chance left at 0 does
  /// not move the numbers drawn after it (recordings made before the option keep their sequence).
  bool chance(double p);

 private:
  std::mt19937_64 engine_;
  double spare_normal_ = 0.0;
  bool has_spare_ = false;
};

}  // namespace tandem
