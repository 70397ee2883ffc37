// Speed of the core algorithms. Results and the command that produced them: docs/benchmarks.md.

#include <benchmark/benchmark.h>

#include "tandem/control/aligner.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/steering/meanshift.hpp"

namespace tandem {
namespace {

// A sampler whose network and noise cost nothing (particles and outputs are drawn once, up
// front): what remains of FkSteering::sample is the steering itself (rewards, weights,
// resampling, best pick, pull) plus copying particles into chunks.
class FreeSampler final : public Sampler {
 public:
  FreeSampler() : particles_(16, 16 * kStateDim), zeros_(ParticleBatch::Zero(16, 16 * kStateDim)) {
    Rng rng(0);
    for (Eigen::Index i = 0; i < particles_.size(); ++i) particles_.data()[i] = 0.01 * rng.normal();
  }
  int steps() const override { return 10; }
  int horizon() const override { return 16; }
  ActionMask mask() const override { return ActionMask::delta_position(); }
  ParticleBatch prior(int particles, Rng&) override { return particles_.topRows(particles); }
  ParticleBatch predict(const ParticleBatch& x, int) override { return zeros_.topRows(x.rows()); }
  std::vector<ActionChunk> clean(const ParticleBatch& x, const ParticleBatch&, int) override {
    return decode(x);
  }
  void step(ParticleBatch&, const ParticleBatch&, int, Rng&) override {}
  std::vector<ActionChunk> decode(const ParticleBatch& x) override {
    std::vector<ActionChunk> chunks;
    chunks.reserve(static_cast<std::size_t>(x.rows()));
    for (Eigen::Index i = 0; i < x.rows(); ++i) {
      chunks.push_back(Eigen::Map<const ActionChunk>(x.row(i).data(), 16, kStateDim));
    }
    return chunks;
  }

 private:
  ParticleBatch particles_;
  ParticleBatch zeros_;
};

void BM_AlignChunk(benchmark::State& state) {
  Rng rng(1);
  ActionChunk chunk(16, kStateDim);
  for (Eigen::Index i = 0; i < chunk.size(); ++i) chunk.data()[i] = rng.normal();
  const Eigen::Vector3d previous(0.1, -0.2, 0.3);
  for (auto _ : state) benchmark::DoNotOptimize(align_chunk(chunk, previous, 3));
}
BENCHMARK(BM_AlignChunk);

// reward + resampling at every one of S = 10 steps, best pick and pull, M = 16, T_p = 16
void BM_SteeringOverheadPerChunk(benchmark::State& state) {
  const Basins basins(0.03, {{{0.45, 0.2, 0.25}, 0.03, 100}});
  const FkSteering steering(basins, SteeringConfig{});
  FreeSampler sampler;
  RobotState current;
  current.pose.position = {0.45, 0.2, 0.25};
  Rng rng(2);
  for (auto _ : state) benchmark::DoNotOptimize(steering.sample(sampler, current, rng));
}
BENCHMARK(BM_SteeringOverheadPerChunk)->Unit(benchmark::kMicrosecond);

// the same free sampler without steering, for the ratio
void BM_BaseSamplePerChunk(benchmark::State& state) {
  FreeSampler sampler;
  Rng rng(2);
  for (auto _ : state) benchmark::DoNotOptimize(sample_base(sampler, rng));
}
BENCHMARK(BM_BaseSamplePerChunk)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace tandem

BENCHMARK_MAIN();
