#include "tandem/study/study_trials.hpp"

#include <fmt/format.h>

#include <atomic>
#include <exception>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "tandem/core/error.hpp"
#include "tandem/policy/checkpoint.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/runtime/remote_policy.hpp"
#include "tandem/sim/population.hpp"
#include "tandem/steering/basins.hpp"

namespace tandem {

StudyCondition parse_condition(const std::string& name, double speed) {
  StudyCondition c{name, speed, false, false};
  if (name == "base") return {name, 1.0, false, false};
  const auto fail = [&] {
    throw ConfigError(fmt::format(
        "unknown condition \"{}\": base, speed, speed+pull, speed+steer or speed+steer+pull",
        name));
  };
  if (name.rfind("speed", 0) != 0) fail();
  std::string rest = name.substr(5);
  if (rest.rfind("+steer", 0) == 0) {
    c.steer = true;
    rest = rest.substr(6);
  }
  if (rest == "+pull") {
    c.pull = true;
  } else if (!rest.empty()) {
    fail();
  }
  return c;
}

sim::CollaboratorProfile trial_person(const std::string& profile, const std::string& population,
                                      int trial, std::uint64_t seed) {
  if (population.empty()) return sim::profile_by_name(profile);
  return sim::population_by_name(population).person(trial, seed);
}

TrialSpec task_trial(std::filesystem::path policy, std::string task,
                     sim::CollaboratorProfile person, double time_limit_s, int t_exec,
                     StudyCondition condition, int particles, std::uint64_t seed) {
  TrialSpec t;
  t.policy = std::move(policy);
  t.task = std::move(task);
  t.person = std::move(person);
  t.time_limit_s = time_limit_s;
  t.t_exec = t_exec;
  t.condition = std::move(condition);
  t.particles = particles;
  t.seed = seed;
  return t;
}

Shard Shard::parse(const std::string& text) {
  Shard s;
  const auto slash = text.find('/');
  try {
    std::size_t used_index = 0, used_count = 0;
    if (slash == std::string::npos) throw std::invalid_argument("no slash");
    s.index = std::stoi(text.substr(0, slash), &used_index);
    s.count = std::stoi(text.substr(slash + 1), &used_count);
    if (used_index != slash || used_count != text.size() - slash - 1)
      throw std::invalid_argument("trailing text");
  } catch (const std::exception&) {
    throw ConfigError(fmt::format("--shard \"{}\" must be i/n, e.g. 0/4", text));
  }
  s.validate("tandem study");
  return s;
}

void Shard::validate(const char* study) const {
  if (count < 1 || index < 0 || index >= count) {
    throw ConfigError(
        fmt::format("{}: --shard {}/{} is not i/n with 0 <= i < n", study, index, count));
  }
}

std::string Shard::name() const { return fmt::format("{}/{}", index, count); }

void require_at_least(const char* study, const char* option, double value, double least) {
  if (!(value >= least))
    throw ConfigError(fmt::format("{}: --{} must be >= {}, got {}", study, option, least, value));
}

namespace {

// a run directory or checkpoint is sampled here; ws://... is a policy server (tandem serve, proxy)
bool is_served(const std::filesystem::path& policy) {
  return policy.string().rfind("ws://", 0) == 0;
}

RolloutEpisode run_trial(const TrialSpec& t, double latency_s, ChunkPolicy& policy, int t_pred,
                         double policy_rate_hz, const TrialDisplay* display = nullptr) {
  RolloutConfig rc;
  rc.env.task = t.task;
  rc.env.profile = t.person;
  rc.env.idle = t.idle;
  rc.env.time_limit = t.time_limit_s;
  rc.stop_after_steps = t.stop_after_steps;
  rc.executor.t_pred = t_pred;
  rc.executor.t_exec = t.t_exec;
  rc.executor.speed = t.condition.speed;
  t.transition.apply(rc.executor);
  rc.executor.align = t.align && t.transition.align;
  rc.executor.latency_s = latency_s;
  rc.executor.mode = latency_s > 0.0 ? InferenceMode::kAsync : InferenceMode::kBlocking;
  rc.executor.policy_rate_hz = policy_rate_hz;
  std::unique_ptr<ChunkPolicy> wrapped;
  if (display && display->wrap) wrapped = display->wrap(policy);
  Rollout rollout(rc, wrapped ? *wrapped : policy);
  Rng rng(t.seed);
  std::function<void(double)> on_step;
  if (display && display->on_step) on_step = [&](double) { display->on_step(rollout.env()); };
  return rollout.run(t.seed, rng, on_step);
}

RolloutEpisode run_local_trial(const TrialSpec& t, double latency_s, const Policy& policy,
                               const Policy* weak, const Basins* basins,
                               const TrialDisplay* display = nullptr) {
  std::optional<FkSteering> steering;
  if (t.condition.steered()) {
    SteeringConfig sc;
    sc.steer = t.condition.steer;
    sc.pull = t.condition.pull;
    sc.particles = t.particles;
    steering.emplace(*basins, sc);
  }
  LocalPolicy local(policy, std::move(steering), t.transition.guidance,
                    weak ? std::optional<Policy>(*weak) : std::nullopt);
  return run_trial(t, latency_s, local, policy.config().window.t_pred,
                   policy.config().window.policy_rate_hz, display);
}

// the basins of a trial that steers or pulls, loaded once into `basins`
void require_basins(const TrialSpec& t, const TrialRunOptions& options,
                    std::optional<Basins>& basins) {
  if (options.basins.empty()) {
    throw ConfigError(
        fmt::format("condition {} steers or pulls: give --basins basins.json", t.condition.name));
  }
  if (!basins) basins.emplace(Basins::load(options.basins));
}

}  // namespace

void run_trials(const std::vector<TrialSpec>& trials, const TrialRunOptions& options,
                const std::function<void(std::size_t, const RolloutEpisode&)>& consume,
                const std::function<void(int, int)>& progress) {
  if (options.jobs < 1) throw ConfigError(fmt::format("--jobs must be >= 1, got {}", options.jobs));
  std::optional<Basins> basins;
  for (const TrialSpec& t : trials) {
    if (is_served(t.policy) && (t.transition.guidance.kind == ChunkGuidance::Kind::kBid ||
                                t.transition.transition == Transition::kRollForward)) {
      throw ConfigError(fmt::format(
          "strategy {}: a policy behind a server ({}) samples without the executor's plan; "
          "run {} with a local policy",
          t.transition.name, t.policy.string(), t.transition.name));
    }
    if (!t.condition.steered()) continue;
    if (is_served(t.policy)) {
      throw ConfigError(fmt::format(
          "condition {}: the policy behind {} is steered by its server (tandem serve --steer "
          "--pull, or tandem proxy); give unsteered conditions",
          t.condition.name, t.policy.string()));
    }
    require_basins(t, options, basins);
  }
  std::atomic<std::size_t> next{0};
  std::atomic<int> done{0};
  std::mutex mutex;
  std::exception_ptr failure;
  const auto worker = [&] {
    // one copy of each policy per thread: a network is not shared between concurrent forwards
    std::map<std::filesystem::path, Policy> policies;
    // a connection per server and for RTC or not: only RTC trials send the plan
    std::map<std::pair<std::filesystem::path, bool>, std::unique_ptr<RemotePolicy>> servers;
    for (std::size_t i = next++; i < trials.size(); i = next++) {
      try {
        const TrialSpec& t = trials[i];
        const double latency_s = t.latency_s.value_or(options.latency_s);
        const auto local = [&](const std::filesystem::path& path) -> const Policy& {
          auto it = policies.find(path);
          if (it == policies.end()) it = policies.emplace(path, Policy::load(path)).first;
          return it->second;
        };
        if (is_served(t.policy)) {
          const bool rtc = t.transition.guidance.kind == ChunkGuidance::Kind::kRtc;
          auto& server = servers[{t.policy, rtc}];
          if (!server)
            server =
                std::make_unique<RemotePolicy>(t.policy.string(), 60.0, api_key_from_environment());
          if (rtc) server->enable_rtc();
          consume(i, run_trial(t, latency_s, *server, server->horizon(), server->policy_rate_hz()));
        } else {
          const Policy& policy = local(t.policy);
          const Policy* weak = t.weak_policy.empty() ? nullptr : &local(t.weak_policy);
          consume(i, run_local_trial(t, latency_s, policy, weak, basins ? &*basins : nullptr));
        }
      } catch (...) {
        std::lock_guard lock(mutex);
        if (!failure) failure = std::current_exception();
        next = trials.size();
      }
      const int d = ++done;
      if (progress) {
        std::lock_guard lock(mutex);
        progress(d, static_cast<int>(trials.size()));
      }
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < std::min<int>(options.jobs, static_cast<int>(trials.size())); ++j)
    threads.emplace_back(worker);
  for (std::thread& t : threads) t.join();
  if (failure) std::rethrow_exception(failure);
}

RolloutEpisode run_displayed_trial(const TrialSpec& t, const TrialRunOptions& options,
                                   const TrialDisplay& display) {
  if (is_served(t.policy)) {
    throw ConfigError(fmt::format("a displayed trial samples in-process; {} is a policy server",
                                  t.policy.string()));
  }
  std::optional<Basins> basins;
  if (t.condition.steered()) require_basins(t, options, basins);
  const Policy policy = Policy::load(t.policy);
  std::optional<Policy> weak;
  if (!t.weak_policy.empty()) weak.emplace(Policy::load(t.weak_policy));
  return run_local_trial(t, t.latency_s.value_or(options.latency_s), policy,
                         weak ? &*weak : nullptr, basins ? &*basins : nullptr, &display);
}

PolicyIdentity policy_identity(const std::filesystem::path& policy) {
  const std::filesystem::path dir = resolve_checkpoint(policy);
  const CheckpointMeta meta = read_checkpoint_meta(dir);
  const auto field = [&](const char* key) {
    if (!meta.dataset.contains(key)) {
      throw DataError(fmt::format("{}: dataset.json has no \"{}\" (retrain with this tandem)",
                                  dir.string(), key));
    }
    return meta.dataset.at(key);
  };
  return {field("task").get<std::string>(),
          meta.config.policy.model.type == PolicyType::kDit ? "dit" : "flow",
          field("train_demos").get<int>() + field("valid_demos").get<int>()};
}

}  // namespace tandem
