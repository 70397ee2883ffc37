#include "tandem/sim/task.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>

#include "tandem/core/error.hpp"
#include "tandem/sim/abstract_assembly.hpp"
#include "tandem/sim/mini_chair.hpp"
#include "tandem/sim/radio.hpp"

namespace tandem::sim {

bool TaskStep::accepts(int object) const {
  return std::find(objects.begin(), objects.end(), object) != objects.end();
}

const TaskLayout& Task::layout() const {
  static const TaskLayout defaults;
  return defaults;
}

const std::vector<std::string>& task_names() {
  static const std::vector<std::string> names = {"mini-chair", "abstract-assembly", "radio"};
  return names;
}

std::unique_ptr<Task> make_task(const std::string& name) {
  if (name == "mini-chair") return std::make_unique<MiniChair>();
  if (name == "abstract-assembly") return std::make_unique<AbstractAssembly>();
  if (name == "radio") return std::make_unique<Radio>();
  throw ConfigError(
      fmt::format("unknown task '{}'; known tasks: {}", name, fmt::join(task_names(), ", ")));
}

}  // namespace tandem::sim
