#include "tandem/policy/trainer.hpp"

#include <ATen/CPUGeneratorImpl.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <numbers>

#include "tandem/core/error.hpp"
#include "tandem/policy/distributed.hpp"
#include "tandem/policy/noise_schedule.hpp"
#include "tandem/policy/threads.hpp"

namespace tandem {

namespace {

std::uint64_t mix_seed(std::uint64_t seed, std::uint64_t step) {
  std::uint64_t z = seed * 0x9E3779B97F4A7C15ULL + step + 1;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return (z ^ (z >> 31)) & 0x7FFFFFFFFFFFULL;
}

// Copies every parameter of `from` into `to` (two networks of the same config).
void copy_parameters(const PolicyNetwork& from, const PolicyNetwork& to) {
  torch::NoGradGuard guard;
  auto source = from->parameters();
  auto target = to->parameters();
  for (std::size_t i = 0; i < source.size(); ++i) target[i].copy_(source[i]);
}

void check_windows(const WindowSet& set, const PolicyConfig& config, const char* which) {
  if (set.size() == 0) return;
  if (set.states.cols() % config.window.obs_horizon != 0 || set.state_dim == 0) {
    throw DataError(fmt::format("{} windows do not hold {} observation frames", which,
                                config.window.obs_horizon));
  }
  if (set.actions.cols() != config.window.t_pred * kStateDim) {
    throw DataError(fmt::format("{} windows hold {} action values, the config needs T_p x 8 = {}",
                                which, set.actions.cols(), config.window.t_pred * kStateDim));
  }
  for (const std::string& key : config.window.image_keys) {
    if (!set.images.contains(key))
      throw DataError(fmt::format("{} windows have no image key \"{}\"", which, key));
  }
}

}  // namespace

TrainingData load_training_data(const std::filesystem::path& file, PolicyConfig& config,
                                int max_demos, std::size_t image_cache_bytes) {
  const Dataset dataset(file);
  if (dataset.demos().empty())
    throw DataError(fmt::format("{}: the dataset holds no demos", file.string()));
  const EpisodeRecord first = dataset.read(dataset.demos().front());
  std::vector<std::string> available;
  for (const auto& [key, _] : first.obs) available.push_back(key);
  config.window.state_keys =
      resolve_keys(config.window.state_keys, available, file.string() + " (policy.state_keys)");
  TrainingData data;
  if (max_demos < 0) throw ConfigError(fmt::format("--max-demos must be >= 0, got {}", max_demos));
  const std::size_t budget =
      max_demos > 0 ? static_cast<std::size_t>(max_demos) : dataset.demos().size();
  if (budget > dataset.demos().size()) {
    throw DataError(fmt::format("{}: --max-demos {} but the dataset holds {} demos", file.string(),
                                max_demos, dataset.demos().size()));
  }
  const std::vector<std::string> kept_demos(
      dataset.demos().begin(), dataset.demos().begin() + static_cast<std::ptrdiff_t>(budget));
  const auto within_budget = [&](const std::vector<std::string>& names) {
    std::vector<std::string> kept;
    for (const std::string& n : names)
      if (std::find(kept_demos.begin(), kept_demos.end(), n) != kept_demos.end()) kept.push_back(n);
    return kept;
  };
  const std::vector<std::string> train = within_budget(dataset.mask("train"));
  const std::vector<std::string> valid = within_budget(dataset.mask("valid"));
  data.train = make_windows(dataset, train, config.window, file.string(), image_cache_bytes);
  if (!valid.empty()) {
    data.valid =
        make_windows(dataset, valid, config.window, file.string(),
                     image_cache_bytes == 0 ? 0 : std::max<std::size_t>(1, image_cache_bytes / 4));
  }
  data.dataset = {{"file", std::filesystem::absolute(file).string()},
                  {"task", dataset.info().task},
                  {"train_demos", train.size()},
                  {"valid_demos", valid.size()},
                  {"train_windows", data.train.size()},
                  {"valid_windows", data.valid.size()},
                  {"fingerprint", fmt::format("{:016x}", data.train.fingerprint)}};
  return data;
}

Trainer::Trainer(RunConfig config, WindowSet train, WindowSet valid, nlohmann::json dataset)
    : train_(std::move(train)), valid_(std::move(valid)) {
  config.policy.validate();
  config.train.validate();
  check_windows(train_, config.policy, "training");
  check_windows(valid_, config.policy, "validation");
  if (train_.size() == 0) throw DataError("trainer: no training windows");
  meta_.config = std::move(config);
  meta_.state_dim = train_.state_dim;
  meta_.dataset = std::move(dataset);
  const PolicyConfig& p = meta_.config.policy;
  // what a server needs to check and split observations (tandem serve's observation_shapes)
  if (train_.state_widths.size() == p.window.state_keys.size()) {
    for (std::size_t i = 0; i < p.window.state_keys.size(); ++i)
      meta_.dataset["state_widths"][p.window.state_keys[i]] = train_.state_widths[i];
  }
  const VisionConfig& v = p.model.vision;
  for (const auto& [key, series] : train_.images) {
    meta_.dataset["image_shapes"][key] = {series.height, series.width, 3};
    if (v.crop_height > series.height || v.crop_width > series.width) {
      throw ConfigError(fmt::format(
          "policy.model.vision crop {} x {} does not fit the dataset's \"{}\" images of {} x {} "
          "(height x width)",
          v.crop_height, v.crop_width, key, series.height, series.width));
    }
  }
  const Eigen::MatrixXd raw_states =
      Eigen::Map<const FrameMatrix>(train_.states.data(),
                                    train_.states.rows() * p.window.obs_horizon, train_.state_dim)
          .cast<double>();
  meta_.states = Normalizer::fit(raw_states, p.state_normalization, "training states");
  const Eigen::MatrixXd raw_actions =
      p.per_step_action_stats
          ? Eigen::MatrixXd(train_.actions.cast<double>())
          : Eigen::MatrixXd(Eigen::Map<const FrameMatrix>(train_.actions.data(),
                                                          train_.actions.rows() * p.window.t_pred,
                                                          kStateDim)
                                .cast<double>());
  meta_.actions = Normalizer::fit(raw_actions, p.action_normalization, "training actions");
  set_compute_threads(meta_.config.train.threads);
  torch::manual_seed(meta_.config.train.seed);
  model_ = PolicyNetwork(p, meta_.state_dim);
  ema_ = PolicyNetwork(p, meta_.state_dim);
  copy_parameters(model_, ema_);
  ema_->eval();
  const TrainConfig& t = meta_.config.train;
  optimizer_ = std::make_unique<torch::optim::AdamW>(model_->parameters(),
                                                     torch::optim::AdamWOptions(t.lr)
                                                         .betas({t.beta1, t.beta2})
                                                         .eps(t.adam_eps)
                                                         .weight_decay(t.weight_decay));
  alphas_cumprod_ = NoiseSchedule::squared_cosine(p.diffusion.train_steps).alphas_cumprod();
}

void Trainer::resume(const std::filesystem::path& checkpoint) {
  const std::filesystem::path dir = resolve_checkpoint(checkpoint);
  CheckpointMeta stored = read_checkpoint_meta(dir);
  if (to_json(stored.config)["policy"] != to_json(meta_.config)["policy"]) {
    throw DataError(
        fmt::format("resume: {} was trained with a different policy config; resume "
                    "needs the same architecture, keys and normalisation",
                    dir.string()));
  }
  if (stored.dataset.value("fingerprint", std::string{}) !=
      meta_.dataset.value("fingerprint", std::string{})) {
    throw DataError(
        fmt::format("resume: {} was trained on other data (dataset fingerprint {} vs {})",
                    dir.string(), stored.dataset.value("fingerprint", std::string{"?"}),
                    meta_.dataset.value("fingerprint", std::string{"?"})));
  }
  load_weights(*model_, dir / "model.pt");
  load_weights(*ema_, dir / "ema.pt");
  const auto optimizer_file = dir / "optimizer.pt";
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(optimizer_file.string());
    optimizer_->load(archive);
  } catch (const c10::Error& e) {
    throw DataError(fmt::format("resume: cannot read optimiser state {}: {}",
                                optimizer_file.string(), e.what_without_backtrace()));
  }
  meta_.states = stored.states;
  meta_.actions = stored.actions;
  meta_.step = stored.step;
  meta_.history = stored.history;
}

double Trainer::learning_rate(int step) const {
  const TrainConfig& t = meta_.config.train;
  if (t.lr_schedule == "constant") {
    return t.warmup_steps > 0 && step < t.warmup_steps ? t.lr * (step + 1) / t.warmup_steps : t.lr;
  }
  if (step < t.warmup_steps) return t.lr * (step + 1) / (t.warmup_steps + 1);
  const int decay = t.decay_steps > 0 ? t.decay_steps : std::max(1, t.steps - t.warmup_steps);
  const double progress = std::min(1.0, static_cast<double>(step - t.warmup_steps) / decay);
  return t.final_lr + (t.lr - t.final_lr) * 0.5 * (1.0 + std::cos(std::numbers::pi * progress));
}

torch::Tensor Trainer::batch_indices(int step, int micro) const {
  const TrainConfig& t = meta_.config.train;
  at::Generator generator = at::make_generator<at::CPUGeneratorImpl>(
      mix_seed(t.seed ^ 0x2545F4914F6CDD1DULL, static_cast<std::uint64_t>(step) * 1024 + micro));
  return torch::randint(train_.size(), {t.batch_size}, generator, torch::kInt64);
}

Trainer::NoiseDraw Trainer::draw_noise(std::int64_t count) const {
  const PolicyConfig& p = meta_.config.policy;
  NoiseDraw draw;
  draw.noise = torch::randn({count, p.window.t_pred, kStateDim}, torch::kFloat32);
  if (p.model.type == PolicyType::kDit) {
    draw.time = torch::randint(p.diffusion.train_steps, {count}, torch::kInt64);
    return draw;
  }
  const torch::Tensor ga =
      torch::_standard_gamma(torch::full({count}, p.flow_beta_a, torch::kFloat32));
  const torch::Tensor gb =
      torch::_standard_gamma(torch::full({count}, p.flow_beta_b, torch::kFloat32));
  draw.time = ga / (ga + gb) * 0.999 + 0.001;
  return draw;
}

torch::Tensor Trainer::batch_loss(PolicyNetwork& network, const WindowSet& set,
                                  const torch::Tensor& indices, const NoiseDraw& draw) {
  const PolicyConfig& p = meta_.config.policy;
  const torch::Tensor contiguous = indices.contiguous();
  const auto* first = contiguous.data_ptr<std::int64_t>();
  const std::vector<std::int64_t> idx(first, first + contiguous.numel());
  const auto b = static_cast<std::int64_t>(idx.size());
  const ObservationTensors obs =
      observation_tensors(meta_.states, p.window.obs_horizon, set.gather_states(idx),
                          set.gather_images(p.window.image_keys, idx));
  Eigen::MatrixXd raw_actions(b, p.window.t_pred * kStateDim);
  for (std::int64_t i = 0; i < b; ++i)
    raw_actions.row(i) = set.actions.row(idx[static_cast<std::size_t>(i)]).cast<double>();
  const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> normalized =
      chunk_codec(p, meta_.actions).normalize_rows(raw_actions).cast<float>();
  torch::Tensor x0 = torch::from_blob(const_cast<float*>(normalized.data()),
                                      {b, p.window.t_pred, kStateDim}, torch::kFloat32)
                         .clone();
  const torch::Tensor memory = network->encode(obs);
  const torch::Tensor& noise = draw.noise;
  if (p.model.type == PolicyType::kDit) {
    if (p.clip_sample) x0 = x0.clamp(-1.0, 1.0);
    const torch::Tensor abar = torch::tensor(alphas_cumprod_, torch::kFloat64)
                                   .index_select(0, draw.time)
                                   .to(torch::kFloat32)
                                   .view({b, 1, 1});
    const torch::Tensor xt = abar.sqrt() * x0 + (1 - abar).sqrt() * noise;
    return torch::mse_loss(network->forward(xt, draw.time.to(torch::kFloat32), memory), noise);
  }
  const torch::Tensor tv = draw.time.view({b, 1, 1});
  const torch::Tensor xt = tv * noise + (1 - tv) * x0;
  return torch::mse_loss(network->forward(xt, draw.time, memory), noise - x0);
}

void Trainer::update_ema() {
  const TrainConfig& t = meta_.config.train;
  double decay = t.ema_decay;
  if (t.ema == "power") {
    const int s = meta_.step - 1;  // diffusers' EMAModel: no averaging on the first update
    decay = s <= 0 ? 0.0 : std::min(t.ema_decay, 1.0 - std::pow(1.0 + s, -t.ema_power));
  }
  torch::NoGradGuard guard;
  auto from = model_->parameters();
  auto to = ema_->parameters();
  for (std::size_t i = 0; i < from.size(); ++i) to[i].mul_(decay).add_(from[i], 1.0 - decay);
}

double Trainer::validation_loss() {
  if (valid_.size() == 0) return -1.0;
  torch::NoGradGuard guard;
  const int count = std::min(valid_.size(), 512);
  torch::manual_seed(mix_seed(meta_.config.train.seed, 0xFFFFFFFFULL));
  double total = 0.0;
  int batches = 0;
  for (int start = 0; start < count; start += meta_.config.train.batch_size) {
    const int end = std::min(count, start + meta_.config.train.batch_size);
    const torch::Tensor indices = torch::arange(start, end, torch::kInt64);
    const NoiseDraw draw = draw_noise(end - start);
    total += batch_loss(ema_, valid_, indices, draw).item<double>() * (end - start);
    batches += end - start;
  }
  return total / batches;
}

std::vector<LossRecord> Trainer::run(const std::filesystem::path& run_dir,
                                     const std::function<void(const TrainProgress&)>& progress) {
  const TrainConfig& t = meta_.config.train;
  const int ranks = group_ ? group_->world_size() : 1;
  const int rank = group_ ? group_->rank() : 0;
  set_compute_threads(t.threads);
  model_->train();
  double loss_sum = 0.0;
  int loss_count = 0;
  auto last_report = std::chrono::steady_clock::now();
  int samples_since = 0;
  while (meta_.step < t.steps) {
    torch::manual_seed(mix_seed(t.seed, static_cast<std::uint64_t>(meta_.step)));
    for (auto& group : optimizer_->param_groups())
      static_cast<torch::optim::AdamWOptions&>(group.options()).lr(learning_rate(meta_.step));
    optimizer_->zero_grad();
    torch::Tensor step_loss_sum = torch::zeros({1}, torch::kFloat32);
    for (int micro = 0; micro < t.grad_accumulation; ++micro) {
      // the whole batch's draws on every rank, then this rank's rows of them
      const std::int64_t share = t.batch_size / ranks;
      const torch::Tensor indices = batch_indices(meta_.step, micro).narrow(0, rank * share, share);
      // the frames of the next micro-batch are read while this one computes
      const bool last_micro = micro + 1 == t.grad_accumulation;
      const torch::Tensor next =
          batch_indices(last_micro ? meta_.step + 1 : meta_.step, last_micro ? 0 : micro + 1)
              .narrow(0, rank * share, share);
      train_.prefetch_images(std::vector<std::int64_t>(
          next.data_ptr<std::int64_t>(), next.data_ptr<std::int64_t>() + next.numel()));
      NoiseDraw draw = draw_noise(t.batch_size);
      if (ranks > 1) {
        draw.noise = draw.noise.narrow(0, rank * share, share);
        draw.time = draw.time.narrow(0, rank * share, share);
        // augmentation draws (random crops) come from a stream of this rank's own
        torch::manual_seed(
            mix_seed(t.seed ^ (0xD1B54A32D192ED03ULL * static_cast<std::uint64_t>(rank)),
                     static_cast<std::uint64_t>(meta_.step) * 1024 + micro));
      }
      torch::Tensor loss = batch_loss(model_, train_, indices, draw) / t.grad_accumulation;
      loss.backward();
      step_loss_sum += loss.detach();
    }
    if (ranks > 1) {
      std::vector<torch::Tensor> shared{step_loss_sum};
      for (torch::Tensor& p : model_->parameters()) {
        if (!p.grad().defined()) p.mutable_grad() = torch::zeros_like(p);
        shared.push_back(p.grad());
      }
      group_->average(shared);
    }
    const double step_loss = step_loss_sum.item<double>();
    if (!std::isfinite(step_loss)) {
      throw Error(fmt::format("training diverged at step {} (loss {}); lower train.lr", meta_.step,
                              step_loss));
    }
    if (t.grad_clip > 0) torch::nn::utils::clip_grad_norm_(model_->parameters(), t.grad_clip);
    optimizer_->step();
    ++meta_.step;
    update_ema();
    loss_sum += step_loss;
    ++loss_count;
    samples_since += t.batch_size * t.grad_accumulation;
    const bool last = meta_.step == t.steps;
    const bool validate = meta_.step % t.valid_every == 0 || last;
    if (rank == 0 && (meta_.step % t.log_every == 0 || validate)) {
      // the training rate, without the validation pass that follows
      const double elapsed =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - last_report).count();
      const double rate = elapsed > 0 ? samples_since / elapsed : 0.0;
      LossRecord record{meta_.step, loss_sum / loss_count, validate ? validation_loss() : -1.0};
      meta_.history.push_back(record);
      if (progress) {
        progress(
            {meta_.step, t.steps, record.loss, record.valid_loss, rate,
             rate > 0 ? (t.steps - meta_.step) * t.batch_size * t.grad_accumulation / rate : 0.0});
      }
      last_report = std::chrono::steady_clock::now();
      samples_since = 0;
      loss_sum = 0.0;
      loss_count = 0;
    }
    if (meta_.step % t.checkpoint_every == 0 || last) {
      // the EMA weights are what a robot runs: never save them non-finite
      for (const torch::Tensor& p : ema_->parameters()) {
        if (!torch::isfinite(p).all().item<bool>()) {
          throw Error(fmt::format(
              "training diverged at step {}: the EMA weights are not finite (check train.ema_*); "
              "no checkpoint written",
              meta_.step));
        }
      }
      if (rank == 0) write_checkpoint(run_dir, meta_, *model_, *ema_, optimizer_.get());
    }
  }
  return meta_.history;
}

void Trainer::set_process_group(std::shared_ptr<ProcessGroup> group) {
  const int ranks = group ? group->world_size() : 1;
  if (meta_.config.train.batch_size % ranks != 0) {
    throw ConfigError(fmt::format(
        "train.batch_size {} (the global batch) does not split over {} ranks; choose a multiple "
        "of {}",
        meta_.config.train.batch_size, ranks, ranks));
  }
  group_ = std::move(group);
}

Policy Trainer::policy() const {
  PolicyNetwork copy(meta_.config.policy, meta_.state_dim);
  copy_parameters(ema_, copy);
  return Policy(meta_, copy);
}

}  // namespace tandem
