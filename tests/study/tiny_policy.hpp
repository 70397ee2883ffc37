#pragma once
// Tiny trained policies for the studies' end-to-end tests: they read only the keys every task
// has (eef_pos, gripper), so any task's simulator can run them.

#include <filesystem>
#include <string>

#include "tandem/policy/policy_config.hpp"

namespace tandem::test {

/// A run directory of a `type` policy trained for 40 steps on `demos` synthetic demos labelled
/// as `task`; trained once per (task, type, demos) and process.
std::filesystem::path tiny_policy(const std::string& task, PolicyType type, int demos = 3);

/// A basins file with one basin at Mini-Chair's waiting pose.
std::filesystem::path tiny_basins();

}  // namespace tandem::test
