#pragma once
// Small synthetic datasets and policy configs shared by the policy, serve and study tests.

#include <filesystem>
#include <string>

#include "tandem/data/dataset.hpp"
#include "tandem/policy/policy_config.hpp"

namespace tandem::test {

/// A synthetic 20 Hz dataset in `dir`/demos.h5: the robot moves along x at a demo-specific speed
/// after a 0.5 s start delay; a "hand_pos" key tells the speed. Actions are the next frame's
/// absolute pose; `action_dims` other than 8 and square images of `image_size` test bad inputs
/// and cameras; `task` is the task the dataset claims to be of.
std::filesystem::path write_dataset(const std::filesystem::path& dir, int demos, int frames,
                                    int action_dims = kStateDim, int image_size = 0,
                                    const std::string& task = "synthetic");

/// A DiT or flow config small enough to train in seconds (T_p 8, hidden 32).
RunConfig tiny_config(PolicyType type);

}  // namespace tandem::test
