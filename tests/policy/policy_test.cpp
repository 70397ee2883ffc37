// LibTorch policies: windows, training, checkpoints and the errors a user can hit.

#include "tandem/policy/policy.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include "oracle.hpp"
#include "policy/synthetic_data.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/forward_batch.hpp"
#include "tandem/policy/networks.hpp"
#include "tandem/policy/row_linear.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/policy/trainer.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;
using test::tiny_config;
using test::write_dataset;

TEST(Windows, CutAtThePolicyRateWithDeltasAndTheLastActionRepeated) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 1, 41);
  const Dataset dataset(file);
  WindowSpec spec;
  spec.t_pred = 4;
  spec.state_keys = {"eef_pos", "hand_pos"};
  const WindowSet w = make_windows(dataset, dataset.demos(), spec, file.string());
  const EpisodeRecord e = dataset.read("demo_0");
  ASSERT_EQ(w.size(), 21);  // ceil(41 / 2)
  EXPECT_EQ(w.state_dim, 6);
  // window 5 observes recorded frames 8 and 10; its reference is frame 10
  EXPECT_FLOAT_EQ(w.states(5, 0), e.obs.at("eef_pos")(8, 0));
  EXPECT_FLOAT_EQ(w.states(5, 6), e.obs.at("eef_pos")(10, 0));
  EXPECT_FLOAT_EQ(w.states(5, 9), e.obs.at("hand_pos")(10, 0));
  EXPECT_FLOAT_EQ(w.reference(5, 0), e.obs.at("eef_pos")(10, 0));
  // window 0 repeats frame 0 as the older observation
  EXPECT_FLOAT_EQ(w.states(0, 0), w.states(0, 6));
  // action j of window k is the command of frame (k + j) * 2 + 1, x made relative
  for (int j = 0; j < 4; ++j) {
    EXPECT_NEAR(w.actions(5, j * 8 + 0), e.actions((5 + j) * 2 + 1, 0) - e.obs.at("eef_pos")(10, 0),
                1e-7);
    EXPECT_FLOAT_EQ(w.actions(5, j * 8 + 7), e.actions((5 + j) * 2 + 1, 7));  // absolute gripper
  }
  // past the end the last command repeats: window 19 needs frames 39, 41 -> 40, 40, 40
  EXPECT_NEAR(w.actions(19, 3 * 8), e.actions(40, 0) - e.obs.at("eef_pos")(38, 0), 1e-7);
  EXPECT_NEAR(w.actions(19, 2 * 8), w.actions(19, 3 * 8), 1e-7);
  EXPECT_EQ(resolve_keys({"eef_pos", "*_pos"}, {"a_quat", "eef_pos", "hand_pos"}, "x"),
            (std::vector<std::string>{"eef_pos", "hand_pos"}));
}

TEST(Trainer, TinyDitOverfitsSavesLoadsBitIdenticallyAndRejectsBadCheckpoints) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 4, 60);
  RunConfig config = tiny_config(PolicyType::kDit);
  TrainingData data = load_training_data(file, config.policy);
  EXPECT_EQ(config.policy.window.state_keys,
            (std::vector<std::string>{"eef_pos", "gripper", "hand_pos"}));
  EXPECT_EQ(data.dataset["valid_demos"].get<int>(), 1);
  Trainer trainer(config, data.train, data.valid, data.dataset);
  const auto history = trainer.run(dir / "run");
  ASSERT_EQ(history.size(), 30U);
  EXPECT_LT(history.back().loss * 10.0, history.front().loss)
      << history.front().loss << " -> " << history.back().loss;
  EXPECT_GT(history.back().valid_loss, 0.0);

  // the EMA policy in memory and the one loaded from disk sample bit-identical chunks
  const Policy in_memory = trainer.policy();
  const Policy loaded = Policy::load(dir / "run");
  const PolicyObservation obs = window_observation(data.valid, 7, {});
  Rng a(3), b(3);
  const ActionChunk ca = sample_base(*in_memory.bind(obs), a);
  const ActionChunk cb = sample_base(*loaded.bind(obs), b);
  EXPECT_EQ(ca, cb);
  EXPECT_TRUE(ca.allFinite());

  const fs::path step = resolve_checkpoint(dir / "run");
  // a checkpoint whose config describes another network
  fs::copy(step, dir / "other", fs::copy_options::recursive);
  nlohmann::json other = read_config_file(dir / "other" / "config.json");
  other["policy"]["model"]["hidden"] = 48;
  std::ofstream(dir / "other" / "config.json") << other.dump();
  try {
    (void)Policy::load(dir / "other");
    FAIL() << "loaded weights into another architecture";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("shape"), std::string::npos) << e.what();
  }
  // a truncated weights file
  fs::copy(step, dir / "truncated", fs::copy_options::recursive);
  fs::resize_file(dir / "truncated" / "ema.pt", fs::file_size(step / "ema.pt") / 2);
  try {
    (void)Policy::load(dir / "truncated");
    FAIL() << "loaded a truncated checkpoint";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("ema.pt"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)Policy::load(dir / "nothing-here"), DataError);
  // an observation of the wrong width
  PolicyObservation bad = obs;
  bad.states.conservativeResize(1, bad.states.cols() - 1);
  EXPECT_THROW((void)loaded.bind(bad), DataError);
  bad = obs;
  bad.states(0, 0) = std::nanf("");
  EXPECT_THROW((void)loaded.bind(bad), DataError);
}

TEST(Trainer, ResumeContinuesTheSameLossCurve) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 3, 40);
  RunConfig config = tiny_config(PolicyType::kFlow);
  config.train.steps = 20;
  config.train.log_every = 1;
  config.train.valid_every = 10;
  TrainingData data = load_training_data(file, config.policy);
  Trainer straight(config, data.train, data.valid, data.dataset);
  const auto full = straight.run(dir / "straight");

  RunConfig half = config;
  half.train.steps = 10;
  Trainer first(half, data.train, data.valid, data.dataset);
  (void)first.run(dir / "resumed");
  Trainer second(config, data.train, data.valid, data.dataset);
  second.resume(dir / "resumed");
  EXPECT_EQ(second.step(), 10);
  const auto resumed = second.run(dir / "resumed");
  ASSERT_EQ(resumed.size(), full.size());
  for (std::size_t i = 0; i < full.size(); ++i) {
    EXPECT_EQ(resumed[i].step, full[i].step);
    EXPECT_EQ(resumed[i].loss, full[i].loss) << "step " << full[i].step;
    EXPECT_EQ(resumed[i].valid_loss, full[i].valid_loss) << "step " << full[i].step;
  }
  // resuming with another architecture is refused
  RunConfig wider = config;
  wider.policy.model.hidden = 64;
  Trainer mismatch(wider, data.train, data.valid, data.dataset);
  EXPECT_THROW(mismatch.resume(dir / "resumed"), DataError);
}

TEST(Trainer, FlowAndImagePoliciesTrainAndSample) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 3, 30, kStateDim, 12);
  RunConfig config = tiny_config(PolicyType::kFlow);
  config.policy.window.image_keys = {"scene_image"};
  config.train.steps = 150;
  TrainingData data = load_training_data(file, config.policy);
  Trainer trainer(config, data.train, data.valid, data.dataset);
  const auto history = trainer.run(dir / "run");
  EXPECT_LT(history.back().loss * 3.0, history.front().loss);
  const Policy policy = Policy::load(dir / "run");
  const PolicyObservation obs = window_observation(data.train, 3, {"scene_image"});
  ASSERT_EQ(obs.images.size(), 1U);
  EXPECT_EQ(obs.images[0].frames(), 2U);
  Rng rng(1);
  const ActionChunk chunk = sample_base(*policy.bind(obs), rng);
  EXPECT_EQ(chunk.rows(), 8);
  EXPECT_TRUE(chunk.allFinite());
  PolicyObservation no_image = obs;
  no_image.images.clear();
  EXPECT_THROW((void)policy.bind(no_image), DataError);
}

TEST(Trainer, DatasetsThatDoNotFitTheConfigAreRejectedWithTheKey) {
  const fs::path dir = test::temp_dir();
  RunConfig config = tiny_config(PolicyType::kDit);
  config.policy.window.state_keys = {"eef_pos", "door_pos"};
  const fs::path file = write_dataset(dir, 2, 20);
  try {
    (void)load_training_data(file, config.policy);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("door_pos"), std::string::npos) << e.what();
  }
  RunConfig images = tiny_config(PolicyType::kDit);
  images.policy.window.image_keys = {"wrist_image"};
  EXPECT_THROW((void)load_training_data(file, images.policy), DataError);
  const fs::path seven = test::temp_dir();
  const fs::path bad = write_dataset(seven, 2, 20, 7);
  RunConfig ok = tiny_config(PolicyType::kDit);
  try {
    (void)load_training_data(bad, ok.policy);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("/data/demo_0: 'actions' is 20 x 7, expected N x 8"),
              std::string::npos)
        << e.what();
  }
}

TEST(Trainer, ADataBudgetKeepsTheFirstDemosOnly) {
  const fs::path file = write_dataset(test::temp_dir(), 4, 20);
  RunConfig config = tiny_config(PolicyType::kDit);
  const TrainingData all = load_training_data(file, config.policy);
  const TrainingData two = load_training_data(file, config.policy, 2);
  EXPECT_EQ(all.dataset["train_demos"].get<int>() + all.dataset["valid_demos"].get<int>(), 4);
  EXPECT_EQ(two.dataset["train_demos"].get<int>() + two.dataset["valid_demos"].get<int>(), 2);
  // equally long demos: half the demos, half the windows (10 per 20-frame demo at 10 Hz)
  EXPECT_EQ(two.train.size() + two.valid.size(), 20U);
  EXPECT_EQ(all.train.size() + all.valid.size(), 40U);
  EXPECT_THROW((void)load_training_data(file, config.policy, 5), DataError);
  EXPECT_THROW((void)load_training_data(file, config.policy, -1), ConfigError);
}

// `config` with the override `assignment` must be refused with a message naming `field`.
void expect_refused(nlohmann::json config, const std::string& assignment,
                    const std::string& field) {
  apply_override(config, assignment);
  try {
    (void)run_config_from_json(config);
    ADD_FAILURE() << assignment << " was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
  }
}

TEST(PolicyConfig, YamlPresetsOverridesAndUnknownFields) {
  for (const char* name : {"dit-small", "flow-small", "dit-paper", "dit-vision", "flow-vision"}) {
    const RunConfig c = run_config_from_json(
        read_config_file(fs::path(TANDEM_SOURCE_DIR) / "configs" / (std::string(name) + ".yaml")));
    EXPECT_EQ(c.name, name);
    EXPECT_EQ(c.policy.window.t_pred, 16);
    EXPECT_EQ(c.policy.window.obs_horizon, 2);
    EXPECT_EQ(c.policy.diffusion.train_steps, 100);
  }
  // the vision presets see two cameras and proprioception, nothing else from the simulator
  for (const char* name : {"dit-vision", "flow-vision"}) {
    const RunConfig v = run_config_from_json(
        read_config_file(fs::path(TANDEM_SOURCE_DIR) / "configs" / (std::string(name) + ".yaml")));
    EXPECT_EQ(v.policy.window.image_keys, (std::vector<std::string>{"scene_image", "wrist_image"}));
    EXPECT_EQ(v.policy.window.state_keys,
              (std::vector<std::string>{"eef_pos", "eef_quat", "gripper"}));
    EXPECT_EQ(v.policy.model.vision.crop_height, 58);
    EXPECT_EQ(run_config_from_json(to_json(v)).policy.model.vision.blocks,
              (std::vector<int>{2, 2, 2, 2}));
  }
  // a state checkpoint from before the ResNet encoder still loads; an image one is refused
  nlohmann::json legacy = to_json(run_config_from_json(
      read_config_file(fs::path(TANDEM_SOURCE_DIR) / "configs" / "dit-small.yaml")));
  legacy["policy"]["model"].erase("vision");
  legacy["policy"]["model"]["image_channels"] = 32;
  EXPECT_NO_THROW((void)run_config_from_json(legacy));
  legacy["policy"]["image_keys"] = {"scene_image"};
  try {
    (void)run_config_from_json(legacy);
    ADD_FAILURE() << "an image policy with the old camera CNN was accepted";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("policy.model.image_channels"), std::string::npos)
        << e.what();
  }
  const nlohmann::json vision =
      read_config_file(fs::path(TANDEM_SOURCE_DIR) / "configs" / "dit-vision.yaml");
  expect_refused(vision, "policy.model.vision.width=24", "policy.model.vision.width");
  expect_refused(vision, "policy.model.vision.blocks=[]", "policy.model.vision.blocks");
  expect_refused(vision, "policy.model.vision.crop_width=0", "policy.model.vision.crop_height");
  expect_refused(vision, "policy.model.vision.depth=3", "policy.model.vision.depth");
  nlohmann::json j = read_config_file(fs::path(TANDEM_SOURCE_DIR) / "configs" / "dit-paper.yaml");
  const RunConfig paper = run_config_from_json(j);
  EXPECT_EQ(paper.policy.model.hidden, 768);
  EXPECT_EQ(paper.policy.model.decoder_layers, 8);
  EXPECT_DOUBLE_EQ(paper.train.lr, 2e-5);
  EXPECT_EQ(paper.train.batch_size * paper.train.grad_accumulation, 320);
  apply_override(j, "train.steps=12");
  apply_override(j, "policy.model.type=flow");
  const RunConfig c = run_config_from_json(j);
  EXPECT_EQ(c.train.steps, 12);
  EXPECT_EQ(c.policy.model.type, PolicyType::kFlow);
  EXPECT_EQ(run_config_from_json(to_json(c)).train.steps, 12);
  expect_refused(j, "train.stpes=3", "train.stpes");
  nlohmann::json heads = j;
  apply_override(heads, "policy.model.heads=7");
  EXPECT_THROW((void)run_config_from_json(heads), ConfigError);
  EXPECT_THROW(apply_override(heads, "no-equals-sign"), ConfigError);
  // values that train "fine" but give NaN EMA weights, the ones a robot runs
  for (const char* bad : {"train.ema_power=-1", "train.adam_eps=0", "train.grad_clip=-1"}) {
    expect_refused(j, bad, std::string(bad).substr(0, std::string(bad).find('=')));
  }
}

TEST(Attention, TheCpuKernelEqualsLibTorchsOpsForSelfAndCrossAttention) {
  torch::manual_seed(3);
  Attention attention(64, 4);
  for (const int keys : {16, 5}) {  // self-attention over 16 action tokens; cross over 5
    const torch::Tensor x = torch::randn({3, 16, 64});
    const torch::Tensor memory = keys == 16 ? x : torch::randn({3, keys, 64});
    torch::Tensor reference;
    {
      torch::AutoGradMode grad(true);  // LibTorch's matmul / softmax path
      reference = attention->forward(x, memory).detach();
    }
    torch::InferenceMode inference;  // attend_cpu
    const torch::Tensor fast = attention->forward(x, memory);
    EXPECT_LT((fast - reference).abs().max().item<float>(), 1e-5F) << keys;
    EXPECT_GT(reference.abs().max().item<float>(), 0.1F);
    for (int i = 0; i < 3; ++i) {  // a sample alone gets the bits it gets among the others
      EXPECT_TRUE(torch::equal(attention->forward(x.narrow(0, i, 1), memory.narrow(0, i, 1)),
                               fast.narrow(0, i, 1)))
          << keys << " keys, sample " << i;
    }
  }
}

// row_linear in the documented order, one element at a time, with std::fma
torch::Tensor row_linear_by_hand(const torch::Tensor& x, const torch::Tensor& w,
                                 const torch::Tensor& b) {
  const auto rows = x.size(0);
  const auto in = x.size(1);
  const auto out = w.size(0);
  torch::Tensor y = torch::empty({rows, out});
  const auto xa = x.accessor<float, 2>();
  const auto wa = w.accessor<float, 2>();
  for (std::int64_t r = 0; r < rows; ++r) {
    for (std::int64_t o = 0; o < out; ++o) {
      float sum = 0.0F;
      for (std::int64_t k = 0; k < in; ++k) sum = std::fma(xa[r][k], wa[o][k], sum);
      y[r][o] = b.defined() ? sum + b[o].item<float>() : sum;
    }
  }
  return y;
}

TEST(RowLinear, EqualsLibTorchsLinearAndItsDocumentedArithmetic) {
  torch::manual_seed(11);
  torch::nn::Linear linear(64, 32);
  {  // with gradients wanted it is LibTorch's linear
    const torch::Tensor x = torch::randn({5, 64}, torch::requires_grad());
    const torch::Tensor y = row_linear(x, linear);
    EXPECT_TRUE(y.requires_grad());
    EXPECT_TRUE(torch::equal(y, torch::linear(x, linear->weight, linear->bias)));
  }
  torch::InferenceMode inference;
  // widths of dit-small (64, 256, 384) and ones off the kernels' blocks (10, 7, 40, 50 and 1
  // outputs: partial registers; 16 and 48: a full last register; 17 and 15 rows: every remainder
  // block; 1 input)
  for (const auto& [in, out] : std::vector<std::pair<int, int>>{
           {64, 384}, {256, 64}, {13, 10}, {67, 7}, {5, 40}, {9, 16}, {3, 48}, {1, 50}, {6, 1}}) {
    const torch::Tensor w = torch::randn({out, in});
    const torch::Tensor b = torch::randn({out});
    for (const int rows : {1, 2, 4, 15, 16, 17}) {
      const torch::Tensor x = torch::randn({rows, in});
      const torch::Tensor y = row_linear(x, w, b);
      const torch::Tensor reference =
          torch::linear(x.to(torch::kFloat64), w.to(torch::kFloat64), b.to(torch::kFloat64));
      EXPECT_LT((y.to(torch::kFloat64) - reference).abs().max().item<double>(), 1e-4)
          << in << " -> " << out << ", " << rows << " rows";
      if (row_linear_available()) {
        const torch::Tensor by_hand = row_linear_by_hand(x, w, b);
        EXPECT_TRUE(torch::equal(y, by_hand)) << in << " -> " << out << ", " << rows << " rows";
        for (const std::string& kernel : row_linear_kernels()) {
          EXPECT_TRUE(torch::equal(row_linear(x, w, b, kernel), by_hand))
              << kernel << ": " << in << " -> " << out << ", " << rows << " rows";
        }
      }
    }
  }
  EXPECT_THROW((void)row_linear(torch::randn({2, 64}), linear->weight, linear->bias, "sse9"),
               ConfigError);
  // few inputs, no bias, strided operands, no rows, no inputs
  if (row_linear_available()) {
    const torch::Tensor w = torch::randn({5, 3});
    const torch::Tensor x3 = torch::randn({4, 3});
    EXPECT_TRUE(torch::equal(row_linear(x3, w, torch::Tensor()),
                             row_linear_by_hand(x3, w, torch::Tensor())));
    const torch::Tensor wide = torch::randn({9, 4});          // a column of it: a strided bias
    const torch::Tensor strided = torch::randn({20, 7}).t();  // [7, 20], not contiguous
    const torch::Tensor wt = torch::randn({20, 9}).t();       // [9, 20]
    EXPECT_TRUE(torch::equal(
        row_linear(strided, wt, wide.select(1, 2)),
        row_linear_by_hand(strided.contiguous(), wt.contiguous(), wide.select(1, 2).contiguous())));
  }
  EXPECT_EQ(row_linear(torch::randn({0, 64}), linear).sizes(), (std::vector<std::int64_t>{0, 32}));
  EXPECT_TRUE(torch::equal(row_linear(torch::randn({2, 0}), torch::randn({3, 0}), torch::ones({3})),
                           torch::ones({2, 3})));
  // batch dimensions are kept and a module's parameters used
  const torch::Tensor x = torch::randn({3, 16, 64});
  if (row_linear_available()) {
    EXPECT_TRUE(
        torch::equal(row_linear(x, linear).reshape({48, 32}),
                     row_linear_by_hand(x.reshape({48, 64}), linear->weight, linear->bias)));
  }
  EXPECT_EQ(row_linear(x, linear).sizes(), (std::vector<std::int64_t>{3, 16, 32}));
  EXPECT_TRUE(torch::allclose(row_linear(x, linear), linear(x), 1e-5, 1e-5));
  // a NaN stays in its row; shapes that do not fit are refused
  torch::Tensor with_nan = torch::randn({4, 64});
  with_nan[2][5] = std::numeric_limits<float>::quiet_NaN();
  const torch::Tensor y = row_linear(with_nan, linear);
  EXPECT_TRUE(torch::isnan(y[2]).all().item<bool>());
  EXPECT_FALSE(torch::isnan(y.index({torch::indexing::Slice(0, 2)})).any().item<bool>());
  EXPECT_THROW((void)row_linear(torch::randn({4, 63}), linear), ConfigError);
  EXPECT_THROW((void)row_linear(x, linear->weight, torch::randn({31})), ConfigError);
}

TEST(RowLinear, ARowGetsTheSameBitsAloneAndAmongOtherRows) {
  if (!row_linear_available()) GTEST_SKIP() << "this CPU lacks AVX2 and FMA";
  torch::manual_seed(12);
  torch::InferenceMode inference;
  const torch::Tensor w = torch::randn({384, 64});
  const torch::Tensor b = torch::randn({384});
  for (int trial = 0; trial < 20; ++trial) {
    const int rows = 1 + trial;
    const torch::Tensor x = torch::randn({rows, 64});
    const torch::Tensor before = torch::randn({(trial * 7) % 23, 64});
    const torch::Tensor after = torch::randn({(trial * 5) % 17, 64});
    const torch::Tensor together = row_linear(torch::cat({before, x, after}), w, b);
    EXPECT_TRUE(torch::equal(together.narrow(0, before.size(0), rows), row_linear(x, w, b)))
        << rows << " rows after " << before.size(0);
  }
}

// A packed weight follows the changes to its tensor that LibTorch counts (in-place arithmetic, in
// inference mode too, a copy, new storage) and tensors freed while others take their memory; one
// not packed follows an optimiser's step.
TEST(RowLinear, APackedWeightFollowsItsTensor) {
  if (!row_linear_available()) GTEST_SKIP() << "this CPU lacks AVX2 and FMA";
  torch::manual_seed(13);
  torch::nn::Linear packed(24, 40);
  torch::nn::Linear linear(24, 40);
  row_linear_pack(*packed);
  torch::Tensor& w = packed->weight;
  const torch::Tensor b = torch::randn({40});
  const auto check = [&](const torch::Tensor& weight, const char* after) {
    const torch::InferenceMode inference;
    const torch::Tensor x = torch::randn({5, 24});
    EXPECT_TRUE(torch::equal(row_linear(x, weight, b), row_linear_by_hand(x, weight, b))) << after;
  };
  check(w, "first use");
  check(w, "second use");
  {
    const torch::NoGradGuard no_grad;
    w.mul_(-2.0);
  }
  check(w, "mul_");
  {
    const torch::InferenceMode inference;  // a normal tensor changed in inference mode
    w.add_(1.0);
  }
  check(w, "add_ in inference mode");
  {
    const torch::NoGradGuard no_grad;
    w.copy_(torch::randn({40, 24}));
  }
  check(w, "copy_");
  w.set_data(torch::randn({40, 24}));
  check(w, "set_data");
  // new storage at the address of the storage packed last, with other values (as when an
  // allocator hands a freed address back), while the old storage lives on and once it is gone
  torch::Tensor memory = torch::randn({40, 24});
  const torch::Tensor first = torch::from_blob(memory.data_ptr(), {40, 24});  // kept alive
  w.set_data(first);
  check(w, "storage over a buffer");
  memory.copy_(torch::randn({40, 24}));
  w.set_data(torch::from_blob(memory.data_ptr(), {40, 24}));
  check(w, "new storage at the old address");
  check(linear->weight, "a weight not packed");
  torch::optim::SGD sgd(linear->parameters(), torch::optim::SGDOptions(0.5));
  linear(torch::randn({3, 24})).square().sum().backward();
  sgd.step();
  check(linear->weight, "an optimiser's step");
  for (int i = 0; i < 50; ++i) {  // packed modules gone, weights not packed in their place
    {
      torch::nn::Linear gone(24, 40);
      row_linear_pack(*gone);
      check(gone->weight, "a module packed");
    }
    check(torch::randn({40, 24}), "a weight made after a packed one is gone");
  }
  // threads sharing one weight get the bits one thread gets, while another repacks it
  const torch::InferenceMode inference;
  const torch::Tensor x = torch::randn({17, 24});
  const torch::Tensor expected = row_linear_by_hand(x, packed->weight, packed->bias);
  std::vector<std::thread> threads;
  std::atomic<int> equal{0};
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&] {
      const torch::InferenceMode in_thread;
      for (int i = 0; i < 50; ++i) equal += torch::equal(row_linear(x, packed), expected) ? 1 : 0;
    });
  }
  threads.emplace_back([&] {
    for (int i = 0; i < 50; ++i) row_linear_pack(*packed);
  });
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(equal.load(), 200);
}

// requests of 1, 3 and 2 particles sampled together: each gets the bits it gets alone (both
// families: DiT reads the memory's mean, flow attends to it), as the network's products are
// row_linear's; to float rounding where its kernel does not run. Also at a width whose rows do not
// fill LibTorch's vector loops (hidden 40, 5 actions), whose last elements go to scalar code.
TEST(ForwardBatch, BatchedRequestsGetTheirBitsAloneForBothFamilies) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 3, 30);
  for (const auto& [type, hidden] :
       std::vector<std::pair<PolicyType, int>>{{PolicyType::kDit, 32},
                                               {PolicyType::kFlow, 32},
                                               {PolicyType::kDit, 40},
                                               {PolicyType::kFlow, 40}}) {
    RunConfig config = tiny_config(type);
    config.train.steps = 30;
    if (hidden != config.policy.model.hidden) {
      config.policy.model.hidden = hidden;
      config.policy.model.heads = 4;
      config.policy.window.t_pred = 5;
    }
    TrainingData data = load_training_data(file, config.policy);
    const fs::path run =
        dir / fmt::format("{}-{}", type == PolicyType::kDit ? "dit" : "flow", hidden);
    Trainer(config, data.train, data.valid, data.dataset).run(run);
    const Policy policy = Policy::load(run);
    const WindowSet windows = data.train;
    for (const std::vector<int>& particles : {std::vector<int>{1, 3, 2}, {2, 2, 2}, {1, 1, 1, 1}}) {
      std::vector<PolicyObservation> observations;
      std::vector<std::vector<ActionChunk>> alone;
      for (std::size_t r = 0; r < particles.size(); ++r) {
        observations.push_back(window_observation(windows, static_cast<int>(5 + 7 * r), {}));
        Rng rng(r);
        alone.push_back(sample_batch(*policy.bind(observations.back()), particles[r], rng));
      }
      std::vector<std::vector<ActionChunk>> together(particles.size());
      std::vector<ForwardBatch::Job> jobs;
      for (std::size_t r = 0; r < particles.size(); ++r) {
        jobs.emplace_back([&, r](ForwardBatch::Seat seat) {
          Rng rng(r);
          together[r] = sample_batch(*seat.bind(policy, observations[r]), particles[r], rng);
        });
      }
      ForwardBatch batch(policy);
      batch.run(jobs);
      EXPECT_EQ(batch.calls(), policy.config().diffusion.inference_steps);
      for (std::size_t r = 0; r < particles.size(); ++r) {
        ASSERT_EQ(together[r].size(), alone[r].size());
        for (std::size_t k = 0; k < alone[r].size(); ++k) {
          if (row_linear_available()) {
            EXPECT_EQ(together[r][k], alone[r][k])
                << particles.size() << " requests, request " << r << ", particle " << k;
          } else {
            EXPECT_LT((together[r][k] - alone[r][k]).cwiseAbs().maxCoeff(), 1e-5);
          }
        }
      }
    }
  }
}

TEST(Threads, SetsTorchThreadsAndRejectsZero) {
  (void)set_compute_threads(1);
  EXPECT_EQ(torch::get_num_threads(), 1);
#if !defined(__SANITIZE_ADDRESS__)     // AddressSanitizer's allocator ignores mallopt
  EXPECT_TRUE(retain_freed_memory());  // glibc accepts both thresholds
#endif
  EXPECT_THROW((void)set_compute_threads(0), ConfigError);
  EXPECT_THROW((void)set_compute_threads(1, 0), ConfigError);
}

TEST(Cli, TrainSampleAndBadInputs) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_dataset(dir, 3, 40);
  const std::string config = (fs::path(TANDEM_SOURCE_DIR) / "configs" / "dit-small.yaml").string();
  const std::string run = (dir / "run").string();
  const auto train =
      test::run_cli("train --config " + config + " --dataset " + file.string() + " --out " + run +
                    " --steps 20 --set policy.state_keys=[eef_pos,hand_pos]"
                    " --set train.log_every=10");
  ASSERT_EQ(train.exit_code, 0) << train.output;
  EXPECT_NE(train.output.find("step 20"), std::string::npos) << train.output;
  const auto again =
      test::run_cli("train --config " + config + " --dataset " + file.string() + " --out " + run +
                    " --steps 20 --set policy.state_keys=[eef_pos]");
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_NE(again.output.find("--resume"), std::string::npos) << again.output;
  const auto a = test::run_cli("sample --policy " + run + " --dataset " + file.string() +
                               " --index 5 --seed 4");
  const auto b = test::run_cli("sample --policy " + run + " --dataset " + file.string() +
                               " --index 5 --seed 4");
  ASSERT_EQ(a.exit_code, 0) << a.output;
  EXPECT_EQ(a.output, b.output);
  EXPECT_EQ(a.output.substr(0, a.output.find('\n')), "dx,dy,dz,qx,qy,qz,qw,g,x,y,z");
  EXPECT_EQ(std::count(a.output.begin(), a.output.end(), '\n'), 17);
  // basins from the demos' waiting stretches (the first 0.5 s at x = 0), then a steered sample
  const std::string basins = (dir / "basins.json").string();
  const auto fitted = test::run_cli("basins --dataset " + file.string() + " --out " + basins +
                                    " --wait-duration 0.4 --min-support 5 --bandwidth 0.02");
  ASSERT_EQ(fitted.exit_code, 0) << fitted.output;
  EXPECT_NE(fitted.output.find("1 basins"), std::string::npos) << fitted.output;
  EXPECT_NE(fitted.output.find("centre [0.0000, 0.1000, 0.2000]"), std::string::npos)
      << fitted.output;
  const auto steered = test::run_cli("sample --policy " + run + " --dataset " + file.string() +
                                     " --index 2 --steer " + basins + " --particles 8 --pull");
  ASSERT_EQ(steered.exit_code, 0) << steered.output;
  EXPECT_EQ(std::count(steered.output.begin(), steered.output.end(), '\n'), 17);
  const auto missing = test::run_cli("sample --policy " + (dir / "none").string() + " --dataset " +
                                     file.string() + " --index 0");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.output.find("neither a run directory"), std::string::npos) << missing.output;
  const auto range =
      test::run_cli("sample --policy " + run + " --dataset " + file.string() + " --index 100000");
  EXPECT_EQ(range.exit_code, 1);
  EXPECT_NE(range.output.find("out of range"), std::string::npos) << range.output;
  EXPECT_NE(
      test::run_cli("evaluate --policy " + run + " --dataset " + file.string() + " --max-windows 0")
          .exit_code,
      0);

  // a checkpoint written at a step that was not logged has no history; resuming it to the same
  // --steps has nothing to do (it used to read history.back() of an empty list)
  const fs::path step = fs::path(run) / "step_0000020";
  std::ofstream(step / "state.json") << R"({"step": 20, "history": []})";
  const auto resumed =
      test::run_cli("train --config " + config + " --dataset " + file.string() + " --out " + run +
                    " --steps 20 --resume --set policy.state_keys=[eef_pos,hand_pos]");
  EXPECT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("nothing to train"), std::string::npos) << resumed.output;
  // hand-edited statistics: the file and the field, not a JSON library's type error
  std::ofstream(step / "normalization.json")
      << R"({"state_dim": 6, "states": {"mode": "zscore", "mean": ["a"], "std": [], "q01": [],)"
         R"( "q99": []}, "actions": {}})";
  const auto edited =
      test::run_cli("sample --policy " + run + " --dataset " + file.string() + " --index 0");
  EXPECT_EQ(edited.exit_code, 1);
  EXPECT_NE(edited.output.find((step / "normalization.json").string() +
                               " states: normalisation field \"mean\" must hold finite numbers"),
            std::string::npos)
      << edited.output;
}

}  // namespace
}  // namespace tandem
