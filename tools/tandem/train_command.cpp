#include <fmt/format.h>
#include <fmt/ranges.h>

#include <filesystem>

#include "commands.hpp"
#include "launch.hpp"
#include "progress.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/distributed.hpp"
#include "tandem/policy/trainer.hpp"

namespace tandem::cli {

void add_train_command(CLI::App& app) {
  struct Options {
    std::string config;
    std::string dataset;
    std::string out;
    bool resume = false;
    std::vector<std::string> overrides;
    std::optional<int> steps, batch_size, threads;
    int max_demos = 0;
    std::optional<std::uint64_t> seed;
    int nproc = 1;
    double rendezvous_timeout_s = 120.0;
  };
  auto o = std::make_shared<Options>();
  CLI::App* cmd = app.add_subcommand("train", "Train a DiT or flow policy on a dataset");
  cmd->add_option("--config", o->config, "policy config (configs/dit-small.yaml, ...)")->required();
  cmd->add_option("--dataset", o->dataset, "demonstrations (.h5)")->required();
  cmd->add_option("--out", o->out, "run directory (checkpoints)")->required();
  cmd->add_flag("--resume", o->resume, "continue from the run directory's latest checkpoint");
  cmd->add_option("--steps", o->steps, "train.steps");
  cmd->add_option("--batch-size", o->batch_size, "train.batch_size");
  cmd->add_option("--seed", o->seed, "train.seed");
  cmd->add_option("--threads", o->threads, "train.threads (torch intra-op threads)");
  cmd->add_option("--max-demos", o->max_demos,
                  "train on the dataset's first N demos only (0: all), for data budgets")
      ->capture_default_str();
  cmd->add_option("--set", o->overrides, "override any config field: --set policy.model.hidden=96");
  cmd->add_option("--nproc", o->nproc,
                  "data-parallel ranks on this machine (one torch thread each; train.batch_size "
                  "stays the global batch); several machines: torchrun's or Slurm's environment")
      ->check(CLI::Range(1, 256))
      ->capture_default_str();
  cmd->add_option("--rendezvous-timeout", o->rendezvous_timeout_s,
                  "seconds a rank waits for the others to join")
      ->check(CLI::Range(0.1, 86400.0))
      ->capture_default_str();
  cmd->callback([o] {
    DistributedConfig where = distributed_from_environment();
    if (o->nproc > 1) {
      if (where.world_size > 1) {
        throw ConfigError(fmt::format(
            "--nproc {} starts its own ranks, but this process is already rank {} of {} "
            "(RANK / WORLD_SIZE are set); drop --nproc or unset them",
            o->nproc, where.rank, where.world_size));
      }
      launch_local_ranks(o->nproc, "--nproc");
      return;
    }
    std::shared_ptr<ProcessGroup> group;
    if (where.world_size > 1) {
      where.rendezvous_timeout =
          std::chrono::milliseconds(static_cast<std::int64_t>(o->rendezvous_timeout_s * 1000.0));
      group = std::make_shared<ProcessGroup>(where);
    }
    const bool lead = where.rank == 0;
    nlohmann::json j = read_config_file(o->config);
    for (const std::string& assignment : o->overrides) apply_override(j, assignment);
    if (o->steps) j["train"]["steps"] = *o->steps;
    if (o->batch_size) j["train"]["batch_size"] = *o->batch_size;
    if (o->seed) j["train"]["seed"] = *o->seed;
    if (o->threads) j["train"]["threads"] = *o->threads;
    RunConfig config = run_config_from_json(j);
    TrainingData data =
        load_training_data(o->dataset, config.policy, o->max_demos,
                           static_cast<std::size_t>(config.train.image_cache_mb) << 20);
    if (lead) {
      fmt::print("{}: {} training windows from {} demos, {} validation windows; state keys {}\n",
                 config.name, data.train.size(), data.dataset["train_demos"].get<int>(),
                 data.valid.size(), fmt::join(config.policy.window.state_keys, ","));
    }
    Trainer trainer(config, std::move(data.train), std::move(data.valid), data.dataset);
    trainer.set_process_group(group);
    if (lead && group) {
      fmt::print("data-parallel: {} ranks, {} samples each per step\n", where.world_size,
                 config.train.batch_size / where.world_size);
    }
    if (o->resume) {
      trainer.resume(o->out);
      if (lead) fmt::print("resuming at step {}\n", trainer.step());
    } else if (std::filesystem::exists(std::filesystem::path(o->out) / "latest")) {
      throw ConfigError(
          fmt::format("{} already holds a run; pass --resume to continue it or "
                      "choose another --out",
                      o->out));
    }
    if (!lead) {
      (void)trainer.run(o->out);
      return;
    }
    Progress progress("train", config.train.steps);
    const auto history = trainer.run(o->out, [&](const TrainProgress& p) {
      progress.update(p.step,
                      p.valid_loss >= 0
                          ? fmt::format("loss {:.4f} valid {:.4f}", p.loss, p.valid_loss)
                          : fmt::format("loss {:.4f} {:.0f} samples/s", p.loss, p.samples_per_s));
    });
    progress.finish();
    if (history.empty()) {
      fmt::print("nothing to train: {} has reached --steps {} already\n", o->out,
                 config.train.steps);
      return;
    }
    const LossRecord& last = history.back();
    fmt::print("step {}: loss {:.5f}, {} -> {}\n", last.step, last.loss,
               last.valid_loss >= 0 ? fmt::format("validation loss {:.5f}", last.valid_loss)
                                    : std::string("no validation windows"),
               o->out);
  });
}

}  // namespace tandem::cli
