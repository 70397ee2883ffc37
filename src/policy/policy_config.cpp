#include "tandem/policy/policy_config.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {

nlohmann::json yaml_to_json(const YAML::Node& node) {
  switch (node.Type()) {
    case YAML::NodeType::Map: {
      nlohmann::json j = nlohmann::json::object();
      for (const auto& kv : node) j[kv.first.as<std::string>()] = yaml_to_json(kv.second);
      return j;
    }
    case YAML::NodeType::Sequence: {
      nlohmann::json j = nlohmann::json::array();
      for (const auto& item : node) j.push_back(yaml_to_json(item));
      return j;
    }
    case YAML::NodeType::Scalar: {
      const std::string text = node.Scalar();
      if (node.Tag() == "!") return text;  // quoted
      if (text == "true" || text == "True") return true;
      if (text == "false" || text == "False") return false;
      if (text == "null" || text == "~") return nullptr;
      try {
        std::size_t used = 0;
        const long long i = std::stoll(text, &used);
        if (used == text.size()) return i;
      } catch (const std::exception&) {
      }
      try {
        std::size_t used = 0;
        const double d = std::stod(text, &used);
        if (used == text.size()) return d;
      } catch (const std::exception&) {
      }
      return text;
    }
    default:
      return nullptr;
  }
}

nlohmann::json parse_yaml(const std::string& text, const std::string& where) {
  try {
    return yaml_to_json(YAML::Load(text));
  } catch (const YAML::Exception& e) {
    throw ConfigError(fmt::format("{}: line {}: {}", where, e.mark.line + 1, e.msg));
  }
}

// Reads the fields of one JSON object and rejects any it does not know.
class Fields {
 public:
  Fields(const nlohmann::json& j, std::string path) : j_(j), path_(std::move(path)) {
    if (!j_.is_object()) throw ConfigError(fmt::format("{} must be a mapping", label()));
  }
  ~Fields() noexcept(false) {
    if (std::uncaught_exceptions() > 0) return;
    for (const auto& [key, _] : j_.items()) {
      if (!used_.contains(key)) {
        throw ConfigError(fmt::format("unknown config field \"{}{}\"", prefix(), key));
      }
    }
  }
  template <typename T>
  void get(const char* key, T& value) {
    used_.insert(key);
    if (!j_.contains(key)) return;
    try {
      value = j_.at(key).get<T>();
    } catch (const nlohmann::json::exception&) {
      throw ConfigError(fmt::format("config field \"{}{}\" has the wrong type: {}", prefix(), key,
                                    j_.at(key).dump()));
    }
  }
  const nlohmann::json* child(const char* key) {
    used_.insert(key);
    return j_.contains(key) ? &j_.at(key) : nullptr;
  }
  [[nodiscard]] std::string prefix() const { return path_.empty() ? "" : path_ + "."; }
  [[nodiscard]] std::string label() const { return path_.empty() ? "the config" : path_; }

 private:
  const nlohmann::json& j_;
  std::string path_;
  std::set<std::string> used_;
};

ActionMask parse_mask(const nlohmann::json& j) {
  if (j.is_string() && j.get<std::string>() == "delta_position")
    return ActionMask::delta_position();
  if (j.is_string() && j.get<std::string>() == "absolute") return ActionMask{};
  if (j.is_array() && j.size() == kStateDim) {
    std::array<bool, kStateDim> delta{};
    for (int i = 0; i < kStateDim; ++i) {
      if (!j[static_cast<std::size_t>(i)].is_boolean()) break;
      delta[static_cast<std::size_t>(i)] = j[static_cast<std::size_t>(i)].get<bool>();
      if (i == kStateDim - 1) return ActionMask(delta);
    }
  }
  throw ConfigError(fmt::format(
      "policy.action_mask must be \"delta_position\", \"absolute\" or a list of {} booleans "
      "(true = delta), got {}",
      kStateDim, j.dump()));
}

nlohmann::json mask_to_json(const ActionMask& mask) {
  if (mask == ActionMask::delta_position()) return "delta_position";
  if (mask == ActionMask{}) return "absolute";
  nlohmann::json j = nlohmann::json::array();
  for (int i = 0; i < kStateDim; ++i) j.push_back(mask.is_delta(i));
  return j;
}

void require(bool ok, const std::string& message) {
  if (!ok) throw ConfigError(message);
}

}  // namespace

PolicyType parse_policy_type(const std::string& text) {
  if (text == "dit") return PolicyType::kDit;
  if (text == "flow") return PolicyType::kFlow;
  throw ConfigError(fmt::format("policy.model.type must be \"dit\" or \"flow\", got \"{}\"", text));
}

void PolicyConfig::validate() const {
  require(model.hidden >= 8, fmt::format("policy.model.hidden must be >= 8, got {}", model.hidden));
  require(model.heads >= 1 && model.hidden % model.heads == 0,
          fmt::format("policy.model.heads must divide policy.model.hidden = {}, got {}",
                      model.hidden, model.heads));
  require(model.encoder_layers >= 0,
          fmt::format("policy.model.encoder_layers must be >= 0, got {}", model.encoder_layers));
  require(model.decoder_layers >= 1,
          fmt::format("policy.model.decoder_layers must be >= 1, got {}", model.decoder_layers));
  require(model.mlp_ratio >= 1,
          fmt::format("policy.model.mlp_ratio must be >= 1, got {}", model.mlp_ratio));
  const VisionConfig& v = model.vision;
  require(v.width >= 16 && v.width % 16 == 0,
          fmt::format("policy.model.vision.width must be a multiple of 16 (GroupNorm takes 16 "
                      "channels per group), got {}",
                      v.width));
  require(!v.blocks.empty() && v.blocks.size() <= 4 &&
              std::all_of(v.blocks.begin(), v.blocks.end(), [](int b) { return b >= 1; }),
          fmt::format("policy.model.vision.blocks must list 1 to 4 stages of >= 1 block, got [{}]",
                      fmt::join(v.blocks, ", ")));
  require(v.keypoints >= 1,
          fmt::format("policy.model.vision.keypoints must be >= 1, got {}", v.keypoints));
  require(v.features >= 1,
          fmt::format("policy.model.vision.features must be >= 1, got {}", v.features));
  require(v.crop_height >= 0 && v.crop_width >= 0 && (v.crop_height == 0) == (v.crop_width == 0),
          fmt::format("policy.model.vision.crop_height and crop_width must both be 0 (no crop) or "
                      "both positive, got {} and {}",
                      v.crop_height, v.crop_width));
  window.validate();
  diffusion.validate();
  require(flow_steps >= 1, fmt::format("policy.flow_steps must be >= 1, got {}", flow_steps));
  require(flow_beta_a > 0 && flow_beta_b > 0,
          fmt::format("policy.flow_beta_a and flow_beta_b must be positive, got {} and {}",
                      flow_beta_a, flow_beta_b));
}

void TrainConfig::validate() const {
  require(steps >= 1, fmt::format("train.steps must be >= 1, got {}", steps));
  require(batch_size >= 1, fmt::format("train.batch_size must be >= 1, got {}", batch_size));
  require(grad_accumulation >= 1,
          fmt::format("train.grad_accumulation must be >= 1, got {}", grad_accumulation));
  require(std::isfinite(lr) && lr > 0, fmt::format("train.lr must be positive, got {}", lr));
  require(std::isfinite(weight_decay) && weight_decay >= 0,
          fmt::format("train.weight_decay must be >= 0, got {}", weight_decay));
  require(std::isfinite(adam_eps) && adam_eps > 0,
          fmt::format("train.adam_eps must be positive, got {}", adam_eps));
  require(
      beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1,
      fmt::format("train.beta1 and train.beta2 must be in [0, 1), got {} and {}", beta1, beta2));
  require(
      lr_schedule == "constant" || lr_schedule == "cosine",
      fmt::format("train.lr_schedule must be \"constant\" or \"cosine\", got \"{}\"", lr_schedule));
  require(warmup_steps >= 0 && decay_steps >= 0 && final_lr >= 0,
          "train.warmup_steps, train.decay_steps and train.final_lr must be >= 0");
  require(ema == "power" || ema == "fixed",
          fmt::format("train.ema must be \"power\" or \"fixed\", got \"{}\"", ema));
  require(ema_decay >= 0 && ema_decay < 1,
          fmt::format("train.ema_decay must be in [0, 1), got {}", ema_decay));
  require(std::isfinite(ema_power) && ema_power > 0,
          fmt::format("train.ema_power must be positive, got {}", ema_power));
  require(std::isfinite(grad_clip) && grad_clip >= 0,
          fmt::format("train.grad_clip must be >= 0, got {}", grad_clip));
  require(threads >= 1, fmt::format("train.threads must be >= 1, got {}", threads));
  require(image_cache_mb >= 0 && image_cache_mb <= (1 << 20),
          fmt::format("train.image_cache_mb must be in 0..1048576 (0: frames in memory), got {}",
                      image_cache_mb));
  require(log_every >= 1 && valid_every >= 1 && checkpoint_every >= 1,
          "train.log_every, train.valid_every and train.checkpoint_every must be >= 1");
}

nlohmann::json read_config_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(fmt::format("cannot read config file {}", path.string()));
  std::stringstream text;
  text << in.rdbuf();
  return parse_yaml(text.str(), path.string());
}

void apply_override(nlohmann::json& config, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError(fmt::format("override \"{}\" must look like field.path=value", assignment));
  }
  const std::string path = assignment.substr(0, eq);
  nlohmann::json* node = &config;
  std::size_t start = 0;
  while (true) {
    const auto dot = path.find('.', start);
    const std::string key = path.substr(start, dot - start);
    if (key.empty())
      throw ConfigError(fmt::format("override \"{}\" has an empty field", assignment));
    if (!node->is_object()) *node = nlohmann::json::object();
    node = &(*node)[key];
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  *node = parse_yaml(assignment.substr(eq + 1), "override " + path);
}

RunConfig run_config_from_json(const nlohmann::json& j) {
  RunConfig c;
  Fields root(j, "");
  root.get("name", c.name);
  if (const auto* p = root.child("policy")) {
    Fields f(*p, "policy");
    PolicyConfig& pc = c.policy;
    bool legacy_camera_cnn = false;
    if (const auto* m = f.child("model")) {
      Fields mf(*m, "policy.model");
      std::string type = "dit";
      mf.get("type", type);
      pc.model.type = parse_policy_type(type);
      mf.get("hidden", pc.model.hidden);
      mf.get("heads", pc.model.heads);
      mf.get("encoder_layers", pc.model.encoder_layers);
      mf.get("decoder_layers", pc.model.decoder_layers);
      mf.get("mlp_ratio", pc.model.mlp_ratio);
      // checkpoints before VisualEncoder saved the old camera CNN's width: harmless for state
      // policies, whose weights are unchanged
      legacy_camera_cnn = mf.child("image_channels") != nullptr;
      if (const auto* v = mf.child("vision")) {
        Fields vf(*v, "policy.model.vision");
        VisionConfig& vc = pc.model.vision;
        vf.get("width", vc.width);
        vf.get("blocks", vc.blocks);
        vf.get("keypoints", vc.keypoints);
        vf.get("features", vc.features);
        vf.get("crop_height", vc.crop_height);
        vf.get("crop_width", vc.crop_width);
      }
    }
    f.get("obs_horizon", pc.window.obs_horizon);
    f.get("t_pred", pc.window.t_pred);
    f.get("policy_rate_hz", pc.window.policy_rate_hz);
    f.get("state_keys", pc.window.state_keys);
    f.get("image_keys", pc.window.image_keys);
    if (legacy_camera_cnn && !pc.window.image_keys.empty()) {
      throw ConfigError(
          "policy.model.image_channels: this image policy was trained with the camera CNN that "
          "policy.model.vision (a ResNet encoder) replaced; retrain it with this tandem version");
    }
    if (const auto* mask = f.child("action_mask")) pc.window.mask = parse_mask(*mask);
    std::string state_norm = to_string(pc.state_normalization);
    std::string action_norm = to_string(pc.action_normalization);
    f.get("per_step_action_stats", pc.per_step_action_stats);
    f.get("state_normalization", state_norm);
    f.get("action_normalization", action_norm);
    pc.state_normalization = parse_normalization(state_norm, "policy.state_normalization");
    pc.action_normalization = parse_normalization(action_norm, "policy.action_normalization");
    if (const auto* d = f.child("diffusion")) {
      Fields df(*d, "policy.diffusion");
      df.get("train_steps", pc.diffusion.train_steps);
      df.get("inference_steps", pc.diffusion.inference_steps);
      df.get("eta", pc.diffusion.eta);
      df.get("clip_sample", pc.clip_sample);
    }
    if (const auto* fl = f.child("flow")) {
      Fields ff(*fl, "policy.flow");
      ff.get("steps", pc.flow_steps);
      ff.get("beta_a", pc.flow_beta_a);
      ff.get("beta_b", pc.flow_beta_b);
    }
    f.get("serve_keys", pc.serve_keys);
  }
  if (const auto* t = root.child("train")) {
    Fields f(*t, "train");
    TrainConfig& tc = c.train;
    f.get("steps", tc.steps);
    f.get("batch_size", tc.batch_size);
    f.get("grad_accumulation", tc.grad_accumulation);
    f.get("lr", tc.lr);
    f.get("weight_decay", tc.weight_decay);
    f.get("beta1", tc.beta1);
    f.get("beta2", tc.beta2);
    f.get("adam_eps", tc.adam_eps);
    f.get("lr_schedule", tc.lr_schedule);
    f.get("warmup_steps", tc.warmup_steps);
    f.get("decay_steps", tc.decay_steps);
    f.get("final_lr", tc.final_lr);
    f.get("ema", tc.ema);
    f.get("ema_power", tc.ema_power);
    f.get("ema_decay", tc.ema_decay);
    f.get("grad_clip", tc.grad_clip);
    f.get("seed", tc.seed);
    f.get("threads", tc.threads);
    f.get("image_cache_mb", tc.image_cache_mb);
    f.get("log_every", tc.log_every);
    f.get("valid_every", tc.valid_every);
    f.get("checkpoint_every", tc.checkpoint_every);
  }
  c.policy.validate();
  c.train.validate();
  return c;
}

nlohmann::json to_json(const RunConfig& c) {
  const PolicyConfig& p = c.policy;
  const TrainConfig& t = c.train;
  return {
      {"name", c.name},
      {"policy",
       {{"model",
         {{"type", p.model.type == PolicyType::kDit ? "dit" : "flow"},
          {"hidden", p.model.hidden},
          {"heads", p.model.heads},
          {"encoder_layers", p.model.encoder_layers},
          {"decoder_layers", p.model.decoder_layers},
          {"mlp_ratio", p.model.mlp_ratio},
          {"vision",
           {{"width", p.model.vision.width},
            {"blocks", p.model.vision.blocks},
            {"keypoints", p.model.vision.keypoints},
            {"features", p.model.vision.features},
            {"crop_height", p.model.vision.crop_height},
            {"crop_width", p.model.vision.crop_width}}}}},
        {"obs_horizon", p.window.obs_horizon},
        {"t_pred", p.window.t_pred},
        {"policy_rate_hz", p.window.policy_rate_hz},
        {"state_keys", p.window.state_keys},
        {"image_keys", p.window.image_keys},
        {"action_mask", mask_to_json(p.window.mask)},
        {"state_normalization", to_string(p.state_normalization)},
        {"action_normalization", to_string(p.action_normalization)},
        {"per_step_action_stats", p.per_step_action_stats},
        {"diffusion",
         {{"train_steps", p.diffusion.train_steps},
          {"inference_steps", p.diffusion.inference_steps},
          {"eta", p.diffusion.eta},
          {"clip_sample", p.clip_sample}}},
        {"flow", {{"steps", p.flow_steps}, {"beta_a", p.flow_beta_a}, {"beta_b", p.flow_beta_b}}},
        {"serve_keys", p.serve_keys}}},
      {"train",
       {{"steps", t.steps},
        {"batch_size", t.batch_size},
        {"grad_accumulation", t.grad_accumulation},
        {"lr", t.lr},
        {"weight_decay", t.weight_decay},
        {"beta1", t.beta1},
        {"beta2", t.beta2},
        {"adam_eps", t.adam_eps},
        {"lr_schedule", t.lr_schedule},
        {"warmup_steps", t.warmup_steps},
        {"decay_steps", t.decay_steps},
        {"final_lr", t.final_lr},
        {"ema", t.ema},
        {"ema_power", t.ema_power},
        {"ema_decay", t.ema_decay},
        {"grad_clip", t.grad_clip},
        {"seed", t.seed},
        {"threads", t.threads},
        {"image_cache_mb", t.image_cache_mb},
        {"log_every", t.log_every},
        {"valid_every", t.valid_every},
        {"checkpoint_every", t.checkpoint_every}}}};
}

}  // namespace tandem
