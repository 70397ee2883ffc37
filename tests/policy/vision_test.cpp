// The camera encoder (Diffusion Policy's image recipe) against python3-torch, its crops, the
// checkpoint's image size, and a trained policy whose only cue is in the image.

#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "oracle.hpp"
#include "policy/synthetic_data.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/networks.hpp"
#include "tandem/policy/trainer.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

std::vector<float> values(const torch::Tensor& t) {
  const torch::Tensor c = t.detach().contiguous().to(torch::kFloat32);
  return {c.data_ptr<float>(), c.data_ptr<float>() + c.numel()};
}

TEST(VisualEncoder, ResNet18WidthHasDiffusionPolicysParameterCountAndSixteenChannelsPerGroup) {
  // VISION.md: torchvision's ResNet-18 without fc (11,176,512) + keypoint conv 512 -> 32
  // (16,416) + Linear 64 -> 64 (4,160)
  VisualEncoder encoder(VisionConfig{.width = 64, .blocks = {2, 2, 2, 2}});
  int64_t count = 0;
  for (const torch::Tensor& p : encoder->parameters()) count += p.numel();
  EXPECT_EQ(count, 11'197'088);
  int norms = 0;
  for (const auto& m : encoder->modules(false)) {
    if (const auto* gn = dynamic_cast<const torch::nn::GroupNormImpl*>(m.get())) {
      EXPECT_EQ(gn->options.num_groups() * 16, gn->options.num_channels());
      ++norms;
    }
  }
  EXPECT_EQ(norms, 20);  // the 20 BatchNorm2d of ResNet-18, each replaced
}

TEST(VisualEncoder, EqualsAPythonTorchReferenceOfTheRecipeWithACentreCrop) {
  torch::manual_seed(3);
  const VisionConfig config{.width = 16,
                            .blocks = {1, 2},
                            .keypoints = 5,
                            .features = 7,
                            .crop_height = 20,
                            .crop_width = 22};
  VisualEncoder encoder(config);
  encoder->eval();
  {
    // GroupNorm's affine parameters start at 1 and 0: give them values the reference must use
    torch::NoGradGuard guard;
    for (auto& item : encoder->named_parameters()) {
      if (item.key().find("norm") != std::string::npos)
        item.value().copy_(torch::rand_like(item.value()) + 0.5);
    }
  }
  // 25 x 27 images: a crop offset of 2.5 per side, which rounds half to even (2) as Python does
  const torch::Tensor images = torch::rand({3, 3, 25, 27}) * 2 - 1;
  nlohmann::json parameters = nlohmann::json::object();
  for (const auto& item : encoder->named_parameters()) {
    parameters[item.key()] = {{"shape", item.value().sizes().vec()},
                              {"data", values(item.value())}};
  }
  const nlohmann::json answer = test::run_oracle({{"op", "visual_encoder"},
                                                  {"parameters", parameters},
                                                  {"blocks", config.blocks},
                                                  {"crop", {config.crop_height, config.crop_width}},
                                                  {"images", values(images)},
                                                  {"images_shape", images.sizes().vec()}});
  torch::NoGradGuard guard;
  const std::vector<float> keypoints = values(encoder->keypoints(images));
  const std::vector<float> features = values(encoder(images));
  const auto expected_keypoints = answer["keypoints"].get<std::vector<float>>();
  const auto expected_features = answer["features"].get<std::vector<float>>();
  ASSERT_EQ(keypoints.size(), 3U * 2 * 5);
  ASSERT_EQ(features.size(), 3U * 7);
  ASSERT_EQ(expected_keypoints.size(), keypoints.size());
  ASSERT_EQ(expected_features.size(), features.size());
  double spread = 0.0;
  for (std::size_t i = 0; i < keypoints.size(); ++i) {
    EXPECT_NEAR(keypoints[i], expected_keypoints[i], 1e-5) << "keypoint value " << i;
    spread = std::max(spread, std::abs(static_cast<double>(keypoints[i] - keypoints[0])));
  }
  EXPECT_GT(spread, 1e-3);  // the keypoints differ: the comparison is not of constants
  for (std::size_t i = 0; i < features.size(); ++i)
    EXPECT_NEAR(features[i], expected_features[i], 1e-5) << "feature " << i;
}

TEST(CropImages, RandomOffsetsCoverEveryPositionButTheLastAndTheCentreRoundsHalfToEven) {
  // pixel (y, x) holds 100 y + x, so a crop's first pixel tells its offset
  const torch::Tensor grid =
      (torch::arange(14).view({14, 1}) * 100 + torch::arange(13).view({1, 13})).to(torch::kFloat32);
  const int n = 4000;
  const torch::Tensor images = grid.expand({n, 3, 14, 13}).contiguous();
  torch::manual_seed(11);
  const torch::Tensor crops = crop_images(images, 10, 10, true);
  ASSERT_EQ(crops.sizes().vec(), (std::vector<int64_t>{n, 3, 10, 10}));
  std::map<int, int> tops, lefts;
  for (int i = 0; i < n; ++i) {
    const int corner = static_cast<int>(crops[i][0][0][0].item<float>());
    ++tops[corner / 100];
    ++lefts[corner % 100];
    EXPECT_EQ(crops[i][2][9][9].item<float>(), static_cast<float>(corner + 909));
  }
  // floor((14 - 10) U) takes 0..3 (never 4), floor((13 - 10) U) takes 0..2, each uniformly
  ASSERT_EQ(tops.size(), 4U);
  ASSERT_EQ(lefts.size(), 3U);
  for (const auto& [offset, count] : tops) {
    EXPECT_LE(offset, 3);
    EXPECT_NEAR(count, n / 4.0, 5 * std::sqrt(n * 0.25 * 0.75)) << "top offset " << offset;
  }
  for (const auto& [offset, count] : lefts) {
    EXPECT_LE(offset, 2);
    EXPECT_NEAR(count, n / 3.0, 5 * std::sqrt(n * (1.0 / 3) * (2.0 / 3)))
        << "left offset " << offset;
  }
  // centre: round(4 / 2) = 2 rows, round(3 / 2) = round(1.5) = 2 columns
  const torch::Tensor centre = crop_images(images.narrow(0, 0, 2), 10, 10, false);
  EXPECT_EQ(centre[1][0][0][0].item<float>(), 202.0F);
  EXPECT_THROW((void)crop_images(images, 15, 10, false), DataError);
}

// 20 Hz demos in which the robot waits 0.6 s and then moves along +x when the scene camera is red
// and -x when it is blue: the state is the same in both until the robot moves.
fs::path write_colour_dataset(const fs::path& dir, int demos, int size) {
  const fs::path file = dir / "colours.h5";
  DatasetInfo info;
  info.task = "synthetic";
  info.fps = 20.0;
  DatasetWriter writer(file, info);
  const int frames = 36;
  for (int d = 0; d < demos; ++d) {
    const bool red = d % 2 == 0;
    const auto x = [&](double t) {
      return static_cast<float>((red ? 1.0 : -1.0) * 0.3 * std::max(0.0, t - 0.6));
    };
    EpisodeRecord e;
    e.task = info.task;
    FrameMatrix pos(frames, 3), quat(frames, 4), grip(frames, 1);
    e.actions.resize(frames, kStateDim);
    ImageSeries scene{size, size, {}};
    for (int i = 0; i < frames; ++i) {
      const double t = i / 20.0;
      e.timestamps.push_back(t);
      pos.row(i) << x(t), 0.1F, 0.2F;
      quat.row(i) << 0, 0, 0, 1;
      grip(i, 0) = 1.0F;
      e.actions.row(i) << x(t + 0.05), 0.1F, 0.2F, 0, 0, 0, 1, 1;
      e.phase.push_back(0);
      e.robot_phase.push_back(0);
      for (int p = 0; p < size * size; ++p) {
        const auto noise = static_cast<std::uint8_t>((p * 37 + i * 11 + d * 5) % 60);
        scene.pixels.push_back(red ? 180 + noise : noise);
        scene.pixels.push_back(noise);
        scene.pixels.push_back(red ? noise : 180 + noise);
      }
    }
    e.obs["eef_pos"] = pos;
    e.obs["eef_quat"] = quat;
    e.obs["gripper"] = grip;
    e.images["scene_image"] = std::move(scene);
    writer.append(e);
  }
  writer.close(3);
  return file;
}

TEST(VisionPolicy, FollowsACueThatOnlyTheImageHoldsAndFlipsWithIt) {
  const fs::path dir = test::temp_dir();
  const fs::path file = write_colour_dataset(dir, 9, 16);
  RunConfig config = test::tiny_config(PolicyType::kFlow);
  config.policy.window.state_keys = {"eef_pos", "gripper"};
  config.policy.window.image_keys = {"scene_image"};
  config.policy.model.vision = {.width = 16,
                                .blocks = {1, 1},
                                .keypoints = 8,
                                .features = 16,
                                .crop_height = 14,
                                .crop_width = 14};
  config.train.steps = 300;
  // frames read on demand through a cache of 32 of the 162 frames the windows use
  TrainingData data = load_training_data(file, config.policy, 0, 32 * 16 * 16 * 3);
  ASSERT_TRUE(data.train.image_cache);
  Trainer trainer(config, data.train, data.valid, data.dataset);
  (void)trainer.run(dir / "run");
  const Policy policy = Policy::load(dir / "run");
  ASSERT_EQ(policy.image_sizes().size(), 1U);
  EXPECT_EQ(policy.image_sizes()[0], (ImageSize{16, 16}));

  // windows of the first 0.4 s: the robot has not moved, the chunk holds its first motion
  Rng rng(5);
  int right = 0, flipped = 0, trials = 0;
  for (int w = 0; w < data.train.size(); ++w) {
    const PolicyObservation obs = window_observation(data.train, w, {"scene_image"});
    const int newest_x = data.train.state_dim;  // frames hold eef_pos, gripper
    if (std::abs(obs.states(0, 0)) > 0.0F || std::abs(obs.states(0, newest_x)) > 0.0F) continue;
    const std::uint8_t* px = obs.images[0].pixels.data();
    const bool red = px[0] > px[2];
    PolicyObservation swapped = obs;
    for (std::size_t p = 0; p + 2 < swapped.images[0].pixels.size(); p += 3)
      std::swap(swapped.images[0].pixels[p], swapped.images[0].pixels[p + 2]);
    const double dx = sample_base(*policy.bind(obs), rng)(7, 0);
    const double swapped_dx = sample_base(*policy.bind(swapped), rng)(7, 0);
    right += (dx > 0) == red ? 1 : 0;
    flipped += (swapped_dx > 0) != red ? 1 : 0;
    ++trials;
  }
  ASSERT_GE(trials, 12);
  // chance is one half; the image is the only thing that tells the direction
  EXPECT_GE(right, trials * 9 / 10) << right << " of " << trials;
  EXPECT_GE(flipped, trials * 9 / 10) << flipped << " of " << trials;

  // the checkpoint's size is the one the policy accepts
  PolicyObservation other = window_observation(data.train, 0, {"scene_image"});
  other.images[0] = ImageSeries{12, 16, std::vector<std::uint8_t>(2 * 12 * 16 * 3, 0)};
  try {
    (void)policy.bind(other);
    ADD_FAILURE() << "a 12 x 16 image reached a policy trained on 16 x 16";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "camera image \"scene_image\" is 12 x 16 (height x width), the policy was "
                  "trained on 16 x 16"),
              std::string::npos)
        << e.what();
  }
  // a crop larger than the dataset's images is refused before training
  config.policy.model.vision.crop_height = 17;
  EXPECT_THROW(Trainer(config, data.train, data.valid, data.dataset), ConfigError);
}

}  // namespace
}  // namespace tandem
