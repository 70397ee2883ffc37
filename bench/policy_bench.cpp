// dit-small / flow-small latency and training speed on synthetic windows (same sizes as the
// Mini-Chair policies: 22 state values per frame). Compare with bench/dit_reference.py, which
// runs the same DiT in python3-torch eager mode; bench/policy_speed.sh runs both side by side.

#include <benchmark/benchmark.h>

#include <filesystem>

#include "tandem/policy/row_linear.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/policy/trainer.hpp"
#include "tandem/steering/fk_steering.hpp"

namespace tandem {
namespace {

constexpr int kStateDimBench = 22;

WindowSet synthetic_windows(int count) {
  WindowSet w;
  w.state_dim = kStateDimBench;
  Rng rng(1);
  w.states.resize(count, 2 * kStateDimBench);
  w.actions.resize(count, 16 * kStateDim);
  w.reference.resize(count, kStateDim);
  for (Eigen::Index i = 0; i < w.states.size(); ++i)
    w.states.data()[i] = static_cast<float>(rng.normal());
  for (Eigen::Index i = 0; i < w.actions.size(); ++i)
    w.actions.data()[i] = static_cast<float>(0.05 * rng.normal());
  w.reference.setZero();
  w.reference.col(kQw).setOnes();
  w.demo.assign(static_cast<std::size_t>(count), 0);
  return w;
}

// Random camera frames for every window's image keys: window i reads frames max(i - 1, 0) and i.
void add_synthetic_images(WindowSet& w, const std::vector<std::string>& keys, int side) {
  Rng rng(3);
  const auto frames = static_cast<std::size_t>(w.size());
  for (const std::string& key : keys) {
    ImageSeries s{side, side, std::vector<std::uint8_t>(frames * side * side * 3)};
    for (std::uint8_t& p : s.pixels) p = static_cast<std::uint8_t>(rng.below(256));
    w.images[key] = std::move(s);
  }
  for (int i = 0; i < w.size(); ++i)
    w.image_frames.insert(w.image_frames.end(), {std::max(i - 1, 0), i});
}

RunConfig preset(const char* name, int steps) {
  RunConfig c = run_config_from_json(
      read_config_file(std::filesystem::path(TANDEM_SOURCE_DIR) / "configs" / name));
  c.policy.window.state_keys = {"synthetic"};
  c.train.steps = steps;
  c.train.log_every = steps;
  c.train.valid_every = steps;
  c.train.checkpoint_every = 1 << 30;
  return c;
}

void chunk_latency(benchmark::State& state, const char* config, bool steer) {
  const RunConfig run = preset(config, 1);
  const std::vector<std::string>& cameras = run.policy.window.image_keys;
  const int side = run.policy.model.vision.crop_height + 8;  // 84 px frames for 76 px crops
  WindowSet training = synthetic_windows(256);
  WindowSet windows = synthetic_windows(8);
  if (!cameras.empty()) {
    add_synthetic_images(training, cameras, side);
    add_synthetic_images(windows, cameras, side);
  }
  Trainer trainer(run, training, {}, {});
  const Policy policy = trainer.policy();
  const PolicyObservation obs = window_observation(windows, 3, cameras);
  SteeringConfig sc;
  sc.particles = static_cast<int>(state.range(0));
  sc.base_outside_basin = false;
  const FkSteering steering(Basins(0.05, {Basin{Eigen::Vector3d::Zero(), 0.1, 10}}), sc);
  Rng rng(2);
  set_compute_threads(static_cast<int>(state.range(1)), static_cast<int>(state.range(2)));
  for (auto _ : state) {
    auto sampler = policy.bind(obs);
    if (steer) {
      benchmark::DoNotOptimize(steering.sample(*sampler, obs.reference, rng));
    } else {
      benchmark::DoNotOptimize(sample_base(*sampler, rng));
    }
  }
}

void BM_DitChunk(benchmark::State& state) {
  chunk_latency(state, "dit-small.yaml", state.range(0) > 1);
}
void BM_FlowChunk(benchmark::State& state) {
  chunk_latency(state, "flow-small.yaml", state.range(0) > 1);
}
// Both cameras' two frames encoded once per chunk, then the DiT's 10 DDIM steps for M particles.
void BM_VisionChunk(benchmark::State& state) {
  chunk_latency(state, "dit-vision.yaml", state.range(0) > 1);
}
// arguments: M, torch threads, OpenBLAS threads (2: its default on this machine)
BENCHMARK(BM_DitChunk)
    ->Args({1, 1, 1})
    ->Args({16, 1, 1})
    ->Args({16, 1, 2})
    ->Args({16, 2, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_FlowChunk)->Args({1, 1, 1})->Args({16, 1, 1})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VisionChunk)->Args({1, 1, 1})->Args({16, 1, 1})->Unit(benchmark::kMillisecond);

// One dit-small forward pass for the rows of 1, 2 and 4 unsteered requests (16 tokens each), as
// ForwardBatch runs them: what a batch shares (LibTorch's work per operation) against what each
// request adds (docs/benchmarks.md "Packed products on AVX-512").
void BM_DitForward(benchmark::State& state) {
  const RunConfig run = preset("dit-small.yaml", 1);
  Trainer trainer(run, synthetic_windows(256), {}, {});
  const Policy policy = trainer.policy();
  set_compute_threads(1);
  const int requests = static_cast<int>(state.range(0));
  const torch::Tensor x = torch::randn({requests, run.policy.window.t_pred, kStateDim});
  const torch::Tensor t = torch::full({requests}, 40.0F);
  const torch::Tensor memory =
      torch::randn({requests, run.policy.window.obs_horizon, run.policy.model.hidden});
  for (auto _ : state) benchmark::DoNotOptimize(policy.forward(x, t, memory));
}
BENCHMARK(BM_DitForward)->Arg(1)->Arg(2)->Arg(4)->Unit(benchmark::kMicrosecond);

void BM_DitTrainStep(benchmark::State& state) {
  constexpr int kSteps = 50;
  for (auto _ : state) {
    state.PauseTiming();
    Trainer trainer(preset("dit-small.yaml", kSteps), synthetic_windows(4096), {}, {});
    const std::filesystem::path dir = std::filesystem::temp_directory_path() / "tandem-bench-run";
    state.ResumeTiming();
    (void)trainer.run(dir);
    state.PauseTiming();
    std::filesystem::remove_all(dir);
    state.ResumeTiming();
  }
  state.counters["ms_per_step"] = benchmark::Counter(
      kSteps, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_DitTrainStep)->Unit(benchmark::kMillisecond)->Iterations(3);

// The two camera encoders of a vision policy at batch 64 x 2 frames: forward, backward of a
// stand-in loss and AdamW, the part of a dit-vision step that grows with the images. Arguments:
// trunk width, image side (cropped by 8 pixels, as 84 -> 76). bench/vision_reference.py times the
// same in python3-torch.
void BM_VisionEncoderTrainStep(benchmark::State& state) {
  const auto width = static_cast<int>(state.range(0));
  const auto side = static_cast<int>(state.range(1));
  set_compute_threads(1);
  torch::manual_seed(1);
  const VisionConfig config{.width = width, .crop_height = side - 8, .crop_width = side - 8};
  std::vector<VisualEncoder> cameras{VisualEncoder(config), VisualEncoder(config)};
  std::vector<torch::Tensor> parameters;
  for (VisualEncoder& c : cameras) {
    c->train();
    for (const torch::Tensor& p : c->parameters()) parameters.push_back(p);
  }
  torch::optim::AdamW optimizer(parameters, torch::optim::AdamWOptions(3e-4));
  const torch::Tensor images = torch::rand({128, 3, side, side}) * 2 - 1;
  const auto step = [&] {
    optimizer.zero_grad();
    torch::Tensor loss = torch::zeros({});
    for (VisualEncoder& c : cameras) loss = loss + c(images).square().mean();
    loss.backward();
    optimizer.step();
  };
  step();  // warm-up, as the Python reference's first step
  for (auto _ : state) step();
  state.counters["images_per_s"] =
      benchmark::Counter(256, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_VisionEncoderTrainStep)
    ->Args({16, 84})
    ->Args({16, 64})
    ->Args({32, 84})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(3);

// What a vision policy's chunk adds: both cameras' two frames encoded once (centre crop).
void BM_VisionEncode(benchmark::State& state) {
  const auto width = static_cast<int>(state.range(0));
  const auto side = static_cast<int>(state.range(1));
  set_compute_threads(1);
  const VisionConfig config{.width = width, .crop_height = side - 8, .crop_width = side - 8};
  std::vector<VisualEncoder> cameras{VisualEncoder(config), VisualEncoder(config)};
  for (VisualEncoder& c : cameras) c->eval();
  const torch::Tensor images = torch::rand({2, 3, side, side}) * 2 - 1;
  torch::InferenceMode guard;
  for (VisualEncoder& c : cameras) (void)c(images);  // warm-up
  for (auto _ : state) {
    for (VisualEncoder& c : cameras) benchmark::DoNotOptimize(c(images));
  }
}
BENCHMARK(BM_VisionEncode)
    ->Args({16, 84})
    ->Args({16, 64})
    ->Args({32, 84})
    ->Unit(benchmark::kMillisecond);

// One product of a dit-small forward pass: LibTorch's linear (OpenBLAS) against row_linear, for
// the rows of one unsteered request (16 tokens; 1 for the modulation), two and four of them
// batched, and a steered one (M = 16: 256).
void linear_product(benchmark::State& state, bool row_stable) {
  set_compute_threads(1);
  const torch::Tensor x = torch::randn({state.range(0), state.range(1)});
  const torch::nn::Linear linear(state.range(1), state.range(2));
  row_linear_pack(*linear);  // as a Policy's network is
  torch::InferenceMode guard;
  for (auto _ : state) {
    benchmark::DoNotOptimize(row_stable ? row_linear(x, linear)
                                        : torch::linear(x, linear->weight, linear->bias));
  }
}
void BM_LinearLibTorch(benchmark::State& state) { linear_product(state, false); }
void BM_LinearRowStable(benchmark::State& state) { linear_product(state, true); }
void linear_shapes(benchmark::internal::Benchmark* b) {
  for (const std::int64_t rows : {1, 16, 32, 64, 256}) {
    for (const auto& [in, out] :
         {std::pair<std::int64_t, std::int64_t>{64, 64}, {64, 256}, {256, 64}, {64, 384}}) {
      b->Args({rows, in, out});
    }
  }
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_LinearLibTorch)->Apply(linear_shapes);
BENCHMARK(BM_LinearRowStable)->Apply(linear_shapes);

}  // namespace
}  // namespace tandem
BENCHMARK_MAIN();
