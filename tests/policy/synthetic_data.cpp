#include "policy/synthetic_data.hpp"

namespace tandem::test {

std::filesystem::path write_dataset(const std::filesystem::path& dir, int demos, int frames,
                                    int action_dims, int image_size, const std::string& task) {
  const std::filesystem::path file = dir / "demos.h5";
  DatasetInfo info;
  info.task = task;
  info.fps = 20.0;
  DatasetWriter writer(file, info);
  for (int d = 0; d < demos; ++d) {
    EpisodeRecord e;
    e.task = task;
    FrameMatrix pos(frames, 3), quat(frames, 4), grip(frames, 1), hand(frames, 3);
    e.actions.resize(frames, action_dims);
    const double speed = 0.05 + 0.02 * d;
    for (int i = 0; i < frames; ++i) {
      const double t = i / 20.0;
      const auto x = [&](double time) {
        return static_cast<float>(std::max(0.0, time - 0.5) * speed);
      };
      e.timestamps.push_back(t);
      pos.row(i) << x(t), 0.1f, 0.2f;
      quat.row(i) << 0, 0, 0, 1;
      grip(i, 0) = t < 1.0 ? 1.0f : 0.0f;
      hand.row(i) << static_cast<float>(speed), 0.3f, 0.1f;
      Eigen::Matrix<float, 1, kStateDim> full;
      full << x(t + 0.05), 0.1f, 0.2f, 0, 0, 0, 1, grip(i, 0);
      Eigen::RowVectorXf a = Eigen::RowVectorXf::Zero(action_dims);
      const int shared = std::min(action_dims, kStateDim);
      a.head(shared) = full.head(shared);
      e.actions.row(i) = a;
      e.phase.push_back(0);
      e.robot_phase.push_back(0);
    }
    e.obs["eef_pos"] = pos;
    e.obs["eef_quat"] = quat;
    e.obs["gripper"] = grip;
    e.obs["hand_pos"] = hand;
    if (image_size > 0) {
      ImageSeries s{image_size, image_size, {}};
      for (int i = 0; i < frames; ++i)
        for (int p = 0; p < image_size * image_size * 3; ++p)
          s.pixels.push_back(static_cast<std::uint8_t>((p * 7 + i * 3 + d * 50) % 256));
      e.images["scene_image"] = std::move(s);
    }
    writer.append(e);
  }
  writer.close(3);
  return file;
}

RunConfig tiny_config(PolicyType type) {
  RunConfig c;
  c.name = "tiny";
  c.policy.model.type = type;
  c.policy.model.hidden = 32;
  c.policy.model.heads = 2;
  c.policy.model.encoder_layers = 1;
  c.policy.model.decoder_layers = 2;
  c.policy.model.mlp_ratio = 2;
  c.policy.model.vision = {.width = 16, .blocks = {1, 1}, .keypoints = 8, .features = 16};
  c.policy.window.t_pred = 8;
  c.policy.window.state_keys = {"eef_pos", "gripper", "*_pos"};
  c.train.steps = 300;
  c.train.batch_size = 32;
  c.train.lr = 2e-3;
  c.train.lr_schedule = "constant";
  c.train.log_every = 10;
  c.train.valid_every = 100;
  c.train.checkpoint_every = 1000;
  c.train.seed = 7;
  return c;
}

}  // namespace tandem::test
