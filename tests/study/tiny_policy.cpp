#include "study/tiny_policy.hpp"

#include <map>
#include <mutex>
#include <tuple>

#include "oracle.hpp"
#include "policy/synthetic_data.hpp"
#include "tandem/policy/trainer.hpp"
#include "tandem/steering/basins.hpp"

namespace tandem::test {

std::filesystem::path tiny_policy(const std::string& task, PolicyType type, int demos) {
  static std::mutex mutex;
  static std::map<std::tuple<std::string, PolicyType, int>, std::filesystem::path> runs;
  std::lock_guard lock(mutex);
  auto& run = runs[{task, type, demos}];
  if (run.empty()) {
    const std::filesystem::path dir(temp_dir());
    RunConfig c = tiny_config(type);
    c.train.steps = 40;
    c.policy.window.state_keys = {"eef_pos", "gripper"};
    TrainingData data =
        load_training_data(write_dataset(dir, demos, 40, kStateDim, 0, task), c.policy);
    Trainer(c, data.train, data.valid, data.dataset).run(dir / "run");
    run = dir / "run";
  }
  return run;
}

std::filesystem::path tiny_basins() {
  static const std::filesystem::path file = [] {
    const std::filesystem::path f = std::filesystem::path(temp_dir()) / "basins.json";
    Basins(0.05, {Basin{Eigen::Vector3d(0.0, -0.04, 0.2), 0.05, 100}}).save(f);
    return f;
  }();
  return file;
}

}  // namespace tandem::test
