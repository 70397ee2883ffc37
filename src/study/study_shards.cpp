#include "tandem/study/study_shards.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <type_traits>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/data_budget_study.hpp"
#include "tandem/study/false_commitment_study.hpp"
#include "tandem/study/jerk_study.hpp"
#include "tandem/study/models_speed_study.hpp"
#include "tandem/study/people_study.hpp"
#include "tandem/study/transitions_study.hpp"
#include "tandem/study/user_study.hpp"

namespace tandem {

namespace fs = std::filesystem;

void write_study_manifest(const fs::path& dir, const StudyManifest& manifest) {
  const nlohmann::ordered_json j{
      {"study", manifest.study}, {"shard", manifest.shard.name()}, {"options", manifest.options}};
  write_file_atomic(dir / "study.json", j.dump(2) + "\n");
}

StudyManifest read_study_manifest(const fs::path& dir) {
  const fs::path file = dir / "study.json";
  std::ifstream in(file);
  if (!in) {
    throw DataError(
        fmt::format("{}: cannot read (every study's results folder has one; is {} "
                    "a study's --out?)",
                    file.string(), dir.string()));
  }
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    return {j.at("study").get<std::string>(), Shard::parse(j.at("shard").get<std::string>()),
            j.at("options").get<std::string>()};
  } catch (const std::exception& e) {
    throw DataError(
        fmt::format("{}: expected {{\"study\": name, \"shard\": \"i/n\", "
                    "\"options\": text}} ({})",
                    file.string(), e.what()));
  }
}

namespace {

// The first line where two option texts differ, for the error message.
std::string first_difference(const std::string& a, const std::string& b) {
  std::istringstream sa(a), sb(b);
  std::string la, lb;
  while (true) {
    const bool ga = static_cast<bool>(std::getline(sa, la));
    const bool gb = static_cast<bool>(std::getline(sb, lb));
    if (!ga && !gb) return "";
    if (!ga) la = "(nothing)";
    if (!gb) lb = "(nothing)";
    if (la != lb) return fmt::format("'{}' vs '{}'", la, lb);
  }
}

// Unit k of a run is in shard k % n at place k / n, so taking one unit from each shard in turn
// restores the run's order; `same_unit` says when consecutive rows are one unit (a participant's
// two sessions).
template <class Row, class SameUnit>
std::vector<Row> interleave(const std::vector<std::vector<Row>>& parts,
                            const std::vector<fs::path>& dirs, SameUnit same_unit) {
  std::vector<std::vector<std::vector<Row>>> units(parts.size());
  std::size_t total = 0;
  for (std::size_t s = 0; s < parts.size(); ++s) {
    for (const Row& r : parts[s]) {
      if (units[s].empty() || !same_unit(units[s].back().back(), r)) units[s].emplace_back();
      units[s].back().push_back(r);
    }
    total += units[s].size();
  }
  std::vector<Row> rows;
  std::vector<std::size_t> next(parts.size(), 0);
  for (std::size_t k = 0; k < total; ++k) {
    const std::size_t s = k % parts.size();
    if (next[s] == units[s].size()) {
      throw DataError(fmt::format(
          "{}: shard {}/{} has {} trials, fewer than its share of the {} in all: not a shard "
          "of the same run as the others",
          dirs[s].string(), s, parts.size(), units[s].size(), total));
    }
    const auto& unit = units[s][next[s]++];
    rows.insert(rows.end(), unit.begin(), unit.end());
  }
  return rows;
}

// Reads every shard's rows with read(dir), restores the run's order and writes the study's files.
template <class Read, class Write, class SameUnit>
void merge_rows(const fs::path& out, const std::vector<fs::path>& dirs, Read read, Write write,
                SameUnit same_unit) {
  std::vector<std::invoke_result_t<Read, const fs::path&>> parts;
  for (const fs::path& dir : dirs) parts.push_back(read(dir));
  write(out, interleave(parts, dirs, same_unit));
}

// read(dir / file), for the studies whose rows are one CSV file
template <class Read>
auto in_folder(const char* file, Read read) {
  return [file, read](const fs::path& dir) { return read(dir / file); };
}

}  // namespace

void merge_study_shards(const fs::path& out, const std::vector<fs::path>& shards) {
  if (shards.empty()) throw ConfigError("study merge: give the shards' results folders");
  std::vector<StudyManifest> manifests;
  for (const fs::path& dir : shards) manifests.push_back(read_study_manifest(dir));
  const StudyManifest& first = manifests.front();
  const int n = first.shard.count;
  std::map<int, fs::path> by_index;  // not sized by the manifests' count, which may be anything
  for (std::size_t i = 0; i < shards.size(); ++i) {
    const StudyManifest& m = manifests[i];
    const std::string where = shards[i].string();
    if (m.study != first.study) {
      throw DataError(fmt::format("{}: a {} shard, {} is a {} shard", where, m.study,
                                  shards.front().string(), first.study));
    }
    if (m.shard.count != n) {
      throw DataError(fmt::format("{}: shard {} of a run in {} parts, {} is shard {}", where,
                                  m.shard.name(), m.shard.count, shards.front().string(),
                                  first.shard.name()));
    }
    if (m.options != first.options) {
      throw DataError(fmt::format("{}: ran with other options than {}: {}", where,
                                  shards.front().string(),
                                  first_difference(m.options, first.options)));
    }
    const auto [slot, added] = by_index.emplace(m.shard.index, shards[i]);
    if (!added) {
      throw DataError(
          fmt::format("{} and {} are both shard {}", slot->second.string(), where, m.shard.name()));
    }
  }
  std::vector<fs::path> dirs;
  for (const auto& [index, dir] : by_index) {
    if (index != static_cast<int>(dirs.size())) break;
    dirs.push_back(dir);
  }
  if (static_cast<int>(dirs.size()) != n) {
    throw DataError(fmt::format("study merge: shard {}/{} is missing", dirs.size(), n));
  }
  const auto each_row = [](const auto&, const auto&) { return false; };
  const std::string& study = first.study;
  if (study == "false-commitments") {
    merge_rows(out, dirs, in_folder("trials.csv", read_trials_csv), write_false_commitment_report,
               each_row);
  } else if (study == "jerk") {
    merge_rows(out, dirs, read_jerk_results, write_jerk_report, each_row);
  } else if (study == "models-speed") {
    merge_rows(out, dirs, in_folder("rollouts.csv", read_model_rollouts), write_models_speed_report,
               each_row);
  } else if (study == "data-budget") {
    merge_rows(out, dirs, in_folder("rollouts.csv", read_budget_rollouts), write_data_budget_report,
               each_row);
  } else if (study == "people") {
    merge_rows(out, dirs, in_folder("rollouts.csv", read_people_rollouts),
               write_people_study_report, each_row);
  } else if (study == "transitions") {
    merge_rows(out, dirs, in_folder("trials.csv", read_transition_trials), write_transitions_report,
               each_row);
  } else if (study == "user-study") {
    merge_rows(
        out, dirs, in_folder("sessions.csv", read_user_sessions), write_user_study_report,
        [](const UserSession& a, const UserSession& b) { return a.participant == b.participant; });
  } else {
    throw DataError(
        fmt::format("{}: unknown study '{}'", (shards.front() / "study.json").string(), study));
  }
  write_study_manifest(out, {study, Shard{}, first.options});
}

}  // namespace tandem
