// Data-parallel training: the environment torchrun and Slurm set, N ranks against one rank at the
// same global batch, and a rendezvous that never completes.

#include "tandem/policy/distributed.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <map>
#include <nlohmann/json.hpp>

#include "oracle.hpp"
#include "policy/synthetic_data.hpp"
#include "tandem/core/error.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

DistributedConfig from(const std::map<std::string, std::string>& env) {
  return distributed_from_environment([&env](const char* name) -> const char* {
    const auto it = env.find(name);
    return it == env.end() ? nullptr : it->second.c_str();
  });
}

void expect_refused(const std::map<std::string, std::string>& env, const std::string& message) {
  try {
    (void)from(env);
    ADD_FAILURE() << "accepted; expected \"" << message << "\"";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
  }
}

TEST(DistributedConfig, ReadsTorchrunsVariablesThenSlurmsAndRefusesBadOnes) {
  const DistributedConfig single = from({});
  EXPECT_EQ(single.world_size, 1);
  EXPECT_EQ(single.rank, 0);
  const DistributedConfig torchrun = from({{"RANK", "3"},
                                           {"WORLD_SIZE", "4"},
                                           {"LOCAL_RANK", "1"},
                                           {"MASTER_ADDR", "node7"},
                                           {"MASTER_PORT", "29400"},
                                           {"SLURM_PROCID", "0"},
                                           {"SLURM_NTASKS", "8"}});
  EXPECT_EQ(torchrun.rank, 3);
  EXPECT_EQ(torchrun.world_size, 4);
  EXPECT_EQ(torchrun.local_rank, 1);
  EXPECT_EQ(torchrun.master_addr, "node7");
  EXPECT_EQ(torchrun.master_port, 29400);
  const DistributedConfig slurm =
      from({{"SLURM_PROCID", "5"}, {"SLURM_NTASKS", "8"}, {"SLURM_LOCALID", "1"}});
  EXPECT_EQ(slurm.rank, 5);
  EXPECT_EQ(slurm.world_size, 8);
  EXPECT_EQ(slurm.local_rank, 1);
  EXPECT_EQ(slurm.master_port, 29500);
  expect_refused({{"RANK", "0"}}, "RANK is set but WORLD_SIZE is not");
  expect_refused({{"RANK", "2"}, {"WORLD_SIZE", "2"}}, "RANK=\"2\" must be an integer in 0..1");
  expect_refused({{"RANK", "0"}, {"WORLD_SIZE", "two"}}, "WORLD_SIZE=\"two\"");
  expect_refused({{"RANK", "0"}, {"WORLD_SIZE", "2"}, {"MASTER_PORT", "70000"}},
                 "MASTER_PORT=\"70000\" must be an integer in 1..65535");
}

// A port nothing listens on (the kernel's ephemeral pick, released again).
int unused_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
  EXPECT_EQ(::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length), 0);
  ::close(fd);
  return ntohs(address.sin_port);
}

// The CLI with the variables torchrun sets (a child process inherits this one's environment).
test::CliResult run_as_rank(const std::string& rank, const std::string& world, int port,
                            const std::string& args) {
  ::setenv("RANK", rank.c_str(), 1);
  ::setenv("WORLD_SIZE", world.c_str(), 1);
  ::setenv("MASTER_ADDR", "127.0.0.1", 1);
  ::setenv("MASTER_PORT", std::to_string(port).c_str(), 1);
  const test::CliResult result = test::run_cli(args);
  for (const char* name : {"RANK", "WORLD_SIZE", "MASTER_ADDR", "MASTER_PORT"}) ::unsetenv(name);
  return result;
}

nlohmann::json loss_history(const fs::path& run) {
  return nlohmann::json::parse(test::read_text(run / "step_0000012" / "state.json"))["history"];
}

// The same 12 steps at a global batch of 16 with one rank and with two ranks of 8 (and, for the
// flow policy, four ranks of 4): the same windows and noise, gradients averaged, so the same
// loss curve within float rounding; only rank 0 writes.
TEST(DataParallel, RanksFollowOneRanksLossCurveAtTheSameGlobalBatch) {
  const fs::path dir = test::temp_dir();
  const fs::path file = test::write_dataset(dir, 3, 40);
  for (const std::string model : {"dit-small", "flow-small"}) {
    const std::string config =
        (fs::path(TANDEM_SOURCE_DIR) / "configs" / (model + ".yaml")).string();
    const std::string common = "train --config " + config + " --dataset " + file.string() +
                               " --steps 12 --batch-size 16 --set policy.state_keys=[eef_pos,"
                               "hand_pos] --set policy.model.hidden=32 --set train.log_every=1"
                               " --set train.warmup_steps=2 --set train.checkpoint_every=12";
    const fs::path one = dir / (model + "-1");
    const test::CliResult single = test::run_cli(common + " --out " + one.string());
    ASSERT_EQ(single.exit_code, 0) << single.output;
    const int ranks = model == "dit-small" ? 2 : 4;
    const fs::path many = dir / (model + "-" + std::to_string(ranks));
    const test::CliResult parallel =
        test::run_cli(common + " --out " + many.string() + " --nproc " + std::to_string(ranks));
    ASSERT_EQ(parallel.exit_code, 0) << parallel.output;
    EXPECT_NE(parallel.output.find(
                  fmt::format("data-parallel: {} ranks, {} samples each", ranks, 16 / ranks)),
              std::string::npos)
        << parallel.output;
    const nlohmann::json a = loss_history(one);
    const nlohmann::json b = loss_history(many);
    ASSERT_EQ(a.size(), 12u);
    ASSERT_EQ(b.size(), 12u);
    double change = 0.0;
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_NEAR(a[i][1].get<double>(), b[i][1].get<double>(), 2e-5) << model << " step " << i;
      if (i > 0) change += std::abs(a[i][1].get<double>() - a[i - 1][1].get<double>());
    }
    EXPECT_GT(change, 1e-3) << "a flat curve would match anything";
    std::vector<std::string> files_one, files_many;
    for (const auto& e : fs::directory_iterator(one)) files_one.push_back(e.path().filename());
    for (const auto& e : fs::directory_iterator(many)) files_many.push_back(e.path().filename());
    std::sort(files_one.begin(), files_one.end());
    std::sort(files_many.begin(), files_many.end());
    EXPECT_EQ(files_one, files_many);
  }
}

TEST(DataParallel, BadRanksRendezvousAndBatchesAreClearErrorsNotHangs) {
  const fs::path dir = test::temp_dir();
  const fs::path file = test::write_dataset(dir, 2, 30);
  const std::string config = (fs::path(TANDEM_SOURCE_DIR) / "configs" / "dit-small.yaml").string();
  const std::string common = "train --config " + config + " --dataset " + file.string() +
                             " --steps 2 --set policy.state_keys=[eef_pos,hand_pos] --out " +
                             (dir / "run").string();
  // rank 1 whose rank 0 never comes; rank 0 whose rank 1 never comes
  for (const std::string rank : {"1", "0"}) {
    const test::CliResult alone =
        run_as_rank(rank, "2", unused_port(), common + " --rendezvous-timeout 1");
    EXPECT_EQ(alone.exit_code, 1) << alone.output;
    EXPECT_NE(alone.output.find("rank " + rank + " of 2: the rendezvous at 127.0.0.1:"),
              std::string::npos)
        << alone.output;
    EXPECT_NE(alone.output.find("did not complete (time-out 1 s per stage"), std::string::npos)
        << alone.output;
  }
  const test::CliResult uneven = test::run_cli(common + " --batch-size 10 --nproc 3");
  EXPECT_EQ(uneven.exit_code, 1);
  EXPECT_NE(uneven.output.find("train.batch_size 10 (the global batch) does not split over 3 "
                               "ranks"),
            std::string::npos)
      << uneven.output;
  EXPECT_NE(uneven.output.find("of 3 failed (exit status 1); the other ranks were stopped"),
            std::string::npos)
      << uneven.output;
  const test::CliResult nested = run_as_rank("0", "2", unused_port(), common + " --nproc 2");
  EXPECT_EQ(nested.exit_code, 1);
  EXPECT_NE(nested.output.find("--nproc 2 starts its own ranks, but this process is already rank "
                               "0 of 2"),
            std::string::npos)
      << nested.output;
}

}  // namespace
}  // namespace tandem
