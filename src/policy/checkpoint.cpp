#include "tandem/policy/checkpoint.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <torch/torch.h>

#include <algorithm>
#include <fstream>
#include <limits>
#include <sstream>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"

namespace tandem {

namespace fs = std::filesystem;

namespace {

nlohmann::json read_json(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw DataError(fmt::format("checkpoint: cannot read {}", file.string()));
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception& e) {
    throw DataError(fmt::format("checkpoint: {} is not valid JSON: {}", file.string(), e.what()));
  }
}

// Mirrors Module::save's nesting (one archive per child module), checking every shape.
void load_module(torch::nn::Module& module, torch::serialize::InputArchive& archive,
                 const fs::path& file, const std::string& prefix) {
  const auto load = [&](const std::string& name, torch::Tensor& target, bool is_buffer) {
    torch::Tensor stored;
    if (!archive.try_read(name, stored, is_buffer)) {
      throw DataError(
          fmt::format("checkpoint: {} has no tensor \"{}{}\"; it was saved from a "
                      "different architecture than config.json describes",
                      file.string(), prefix, name));
    }
    if (stored.sizes() != target.sizes()) {
      throw DataError(
          fmt::format("checkpoint: tensor \"{}{}\" in {} has shape [{}], the config's "
                      "network needs [{}]",
                      prefix, name, file.string(), fmt::join(stored.sizes(), ", "),
                      fmt::join(target.sizes(), ", ")));
    }
    target.copy_(stored);
  };
  for (auto& item : module.named_parameters(/*recurse=*/false))
    load(item.key(), item.value(), false);
  for (auto& item : module.named_buffers(/*recurse=*/false)) load(item.key(), item.value(), true);
  for (auto& child : module.named_children()) {
    torch::serialize::InputArchive child_archive;
    if (!archive.try_read(child.key(), child_archive)) {
      throw DataError(
          fmt::format("checkpoint: {} has no module \"{}{}\"; it was saved from a "
                      "different architecture than config.json describes",
                      file.string(), prefix, child.key()));
    }
    load_module(*child.value(), child_archive, file, prefix + child.key() + ".");
  }
}

std::string step_name(int step) { return fmt::format("step_{:07d}", step); }

}  // namespace

fs::path resolve_checkpoint(const fs::path& path) {
  if (fs::exists(path / "config.json")) return path;
  const fs::path latest = path / "latest";
  if (fs::exists(latest)) {
    std::ifstream in(latest);
    std::string name;
    std::getline(in, name);
    const fs::path step = path / name;
    if (!name.empty() && fs::exists(step / "config.json")) return step;
    throw DataError(fmt::format("checkpoint: {} names \"{}\", which holds no config.json",
                                latest.string(), name));
  }
  throw DataError(fmt::format(
      "checkpoint: {} is neither a run directory (with a `latest` file) nor a step directory "
      "(with config.json)",
      path.string()));
}

void write_checkpoint(const fs::path& run_dir, const CheckpointMeta& meta, torch::nn::Module& model,
                      torch::nn::Module& ema, torch::optim::Optimizer* optimizer) {
  const std::string name = step_name(meta.step);
  const fs::path temporary = run_dir / (name + ".partial");
  const fs::path final_dir = run_dir / name;
  std::error_code ec;
  fs::remove_all(temporary, ec);
  fs::create_directories(temporary, ec);
  if (ec) {
    throw Error(fmt::format("checkpoint: cannot create {}: {}", temporary.string(), ec.message()));
  }
  nlohmann::json history = nlohmann::json::array();
  for (const LossRecord& r : meta.history) history.push_back({r.step, r.loss, r.valid_loss});
  write_file_atomic(temporary / "config.json", to_json(meta.config).dump(2));
  write_file_atomic(temporary / "normalization.json",
                    nlohmann::json{{"state_dim", meta.state_dim},
                                   {"states", meta.states.to_json()},
                                   {"actions", meta.actions.to_json()}}
                        .dump(2));
  write_file_atomic(temporary / "dataset.json", meta.dataset.dump(2));
  write_file_atomic(
      temporary / "state.json",
      nlohmann::json{{"step", meta.step}, {"tandem_version", TANDEM_VERSION}, {"history", history}}
          .dump());
  try {
    torch::serialize::OutputArchive model_archive, ema_archive;
    model.save(model_archive);
    model_archive.save_to((temporary / "model.pt").string());
    ema.save(ema_archive);
    ema_archive.save_to((temporary / "ema.pt").string());
    if (optimizer) {
      torch::serialize::OutputArchive optimizer_archive;
      optimizer->save(optimizer_archive);
      optimizer_archive.save_to((temporary / "optimizer.pt").string());
    }
  } catch (const c10::Error& e) {
    throw Error(fmt::format("checkpoint: writing weights to {} failed: {}", temporary.string(),
                            e.what_without_backtrace()));
  }
  // on disk before `latest` names it and the older steps are deleted: after a power cut,
  // `latest` never points at weights that were still in the page cache
  for (const char* weights : {"model.pt", "ema.pt", "optimizer.pt"}) {
    if (fs::exists(temporary / weights)) sync_to_disk(temporary / weights);
  }
  sync_to_disk(temporary);
  fs::remove_all(final_dir, ec);
  fs::rename(temporary, final_dir, ec);
  if (ec) {
    throw Error(fmt::format("checkpoint: cannot rename {} to {}: {}", temporary.string(),
                            final_dir.string(), ec.message()));
  }
  sync_to_disk(run_dir);
  write_file_atomic(run_dir / "latest", name + "\n");
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    const std::string other = entry.path().filename().string();
    if (entry.is_directory() && other.starts_with("step_") && other != name)
      fs::remove_all(entry.path(), ec);
  }
}

CheckpointMeta read_checkpoint_meta(const fs::path& step_dir) {
  CheckpointMeta meta;
  try {
    meta.config = run_config_from_json(read_json(step_dir / "config.json"));
  } catch (const ConfigError& e) {
    throw DataError(
        fmt::format("checkpoint: {}: {}", (step_dir / "config.json").string(), e.what()));
  }
  const fs::path norm_file = step_dir / "normalization.json";
  const nlohmann::json norm = read_json(norm_file);
  if (!norm.contains("state_dim") || !norm["state_dim"].is_number_integer() ||
      !norm.contains("states") || !norm.contains("actions")) {
    throw DataError(
        fmt::format("checkpoint: {} needs state_dim, states and actions", norm_file.string()));
  }
  const auto state_dim = norm["state_dim"].get<std::int64_t>();
  if (state_dim < 1 || state_dim > std::numeric_limits<int>::max()) {
    throw DataError(fmt::format("checkpoint: {}: state_dim must be a positive int, got {}",
                                norm_file.string(), state_dim));
  }
  meta.state_dim = static_cast<int>(state_dim);
  meta.states =
      Normalizer::from_json(norm["states"], meta.state_dim, norm_file.string() + " states");
  const PolicyConfig& policy = meta.config.policy;
  meta.actions = Normalizer::from_json(
      norm["actions"], policy.per_step_action_stats ? policy.window.t_pred * kStateDim : kStateDim,
      norm_file.string() + " actions");
  meta.dataset = read_json(step_dir / "dataset.json");
  const fs::path state_file = step_dir / "state.json";
  const nlohmann::json state = read_json(state_file);
  try {
    meta.step = state.at("step").get<int>();
    for (const auto& r : state.at("history"))
      meta.history.push_back({r.at(0).get<int>(), r.at(1).get<double>(), r.at(2).get<double>()});
  } catch (const nlohmann::json::exception& e) {
    throw DataError(fmt::format("checkpoint: {} is malformed: {}", state_file.string(), e.what()));
  }
  return meta;
}

void load_weights(torch::nn::Module& module, const fs::path& file) {
  if (!fs::exists(file))
    throw DataError(fmt::format("checkpoint: {} does not exist", file.string()));
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(file.string());
  } catch (const c10::Error& e) {
    throw DataError(
        fmt::format("checkpoint: {} is not a readable weights file (truncated or "
                    "corrupt?): {}",
                    file.string(), e.what_without_backtrace()));
  }
  torch::NoGradGuard no_grad;
  load_module(module, archive, file, "");
}

std::vector<ImageSize> image_sizes(const CheckpointMeta& meta) {
  const nlohmann::json& dataset = meta.dataset;
  const nlohmann::json shapes =
      dataset.is_object() && dataset.contains("image_shapes") && dataset["image_shapes"].is_object()
          ? dataset["image_shapes"]
          : nlohmann::json::object();
  std::vector<ImageSize> sizes;
  const auto side = [](const nlohmann::json& d) {
    return d.is_number_integer() && d.get<std::int64_t>() >= 1 && d.get<std::int64_t>() <= 4096;
  };
  for (const std::string& key : meta.config.policy.window.image_keys) {
    const auto it = shapes.find(key);
    const bool valid = it != shapes.end() && it->is_array() && it->size() == 3 && side((*it)[0]) &&
                       side((*it)[1]) && (*it)[2].is_number_integer() &&
                       (*it)[2].get<std::int64_t>() == 3;
    if (!valid) {
      throw DataError(fmt::format(
          "checkpoint: dataset.json image_shapes[\"{}\"] must be [height, width, 3] with sides "
          "of 1 to 4096 pixels, got {} "
          "(retrain with this tandem version)",
          key, it == shapes.end() ? std::string("nothing") : it->dump()));
    }
    sizes.push_back({(*it)[0].get<int>(), (*it)[1].get<int>()});
  }
  return sizes;
}

}  // namespace tandem
