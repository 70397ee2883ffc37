#pragma once
// Studies split across processes (`--shard i/n`, e.g. a cluster job array): every results folder
// names its study and shard in study.json, and merging the shards of one run writes the same
// files, byte for byte, as the run in one process.

#include <filesystem>
#include <string>
#include <vector>

#include "tandem/study/study_trials.hpp"

namespace tandem {

/// What a results folder holds: its study.json.
struct StudyManifest {
  std::string study;  ///< false-commitments, jerk, models-speed, data-budget, people, transitions
                      ///< or user-study
  Shard shard;
  /// The options the study ran with (not where it wrote, its threads or its shard): shards of
  /// one run have the same.
  std::string options;
};

/// Writes dir/study.json atomically.
void write_study_manifest(const std::filesystem::path& dir, const StudyManifest& manifest);

/// Reads dir/study.json; throws DataError naming the file when it is missing or malformed.
[[nodiscard]] StudyManifest read_study_manifest(const std::filesystem::path& dir);

/// Merges the results folders of the n shards of one study run into `out` (every file the study
/// writes, and study.json as shard 0/1). Throws DataError naming the folder when they are not
/// exactly the shards of one run: another study or other options, a shard missing or twice.
void merge_study_shards(const std::filesystem::path& out,
                        const std::vector<std::filesystem::path>& shards);

}  // namespace tandem
