// Every study split into shards and merged writes the same files, byte for byte, as one run in
// one process; merge refuses folders that are not exactly the shards of one run.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/study/study_shards.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

std::set<std::string> file_names(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.insert(entry.path().filename());
  return names;
}

void expect_same_folder(const fs::path& merged, const fs::path& whole) {
  ASSERT_EQ(file_names(merged), file_names(whole));
  for (const std::string& name : file_names(whole))
    EXPECT_EQ(test::read_text(merged / name), test::read_text(whole / name)) << name;
}

// runs `args` whole and as `n` shards, merges the shards (given in reverse order); returns the
// folder that holds whole/ and s<i>/
fs::path run_whole_and_shards(const std::string& args, int n) {
  const fs::path dir = test::temp_dir();
  const auto whole = test::run_cli(args + " --jobs 2 --out " + (dir / "whole").string());
  EXPECT_EQ(whole.exit_code, 0) << whole.output;
  std::string shards;
  for (int i = 0; i < n; ++i) {
    const fs::path part = dir / fmt::format("s{}", i);
    const auto run =
        test::run_cli(args + fmt::format(" --jobs 1 --shard {}/{} --out ", i, n) + part.string());
    EXPECT_EQ(run.exit_code, 0) << run.output;
    EXPECT_NE(run.output.find(fmt::format("shard {}/{}", i, n)), std::string::npos) << run.output;
    shards = " " + part.string() + shards;
  }
  const auto merged = test::run_cli("study merge --out " + (dir / "merged").string() + shards);
  EXPECT_EQ(merged.exit_code, 0) << merged.output;
  EXPECT_NE(merged.output.find("report: " + (dir / "merged" / "index.html").string()),
            std::string::npos)
      << merged.output;
  return dir;
}

TEST(StudyShards, EveryStudyMergesIntoTheFilesOfOneRun) {
  const std::string mini_chair = test::tiny_policy("mini-chair", PolicyType::kDit).string();
  const std::string assembly = test::tiny_policy("abstract-assembly", PolicyType::kFlow).string();
  const std::string radio = test::tiny_policy("radio", PolicyType::kFlow, 2).string() + "," +
                            test::tiny_policy("radio", PolicyType::kFlow, 3).string();
  const std::string basins = test::tiny_basins().string();
  struct Case {
    const char* study;
    std::string args;
    int shards;
  };
  const Case cases[] = {
      {"false-commitments",
       "--policy " + mini_chair + " --basins " + basins +
           " --t-exec 4 --conditions speed,speed+steer+pull --trials 2 --duration 1.5 "
           "--particles 4",
       3},
      {"jerk", "--policy " + mini_chair + " --t-exec 4,8 --episodes 2 --duration 1.5", 3},
      {"models-speed", "--policy " + mini_chair + "," + assembly + " --episodes 1 --duration 1.5",
       2},
      {"data-budget", "--policy " + radio + " --episodes 2 --duration 1.5", 2},
      {"people",
       "--policy " + mini_chair + "," +
           test::tiny_policy("mini-chair", PolicyType::kDit, 2).string() +
           " --labels three,two --population new-outside --episodes 2 --duration 1.5",
       2},
      // 3 participants in 2 shards: {0, 2} and {1}, both sessions each
      {"user-study",
       "--policy " + mini_chair + " --basins " + basins +
           " --t-exec 4,8 --participants 3 --duration 1.5 --particles 4",
       2},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.study);
    const fs::path dir =
        run_whole_and_shards(fmt::format("study {} {}", c.study, c.args), c.shards);
    expect_same_folder(dir / "merged", dir / "whole");
    const StudyManifest m = read_study_manifest(dir / "s1");
    EXPECT_EQ(m.study, c.study);
    EXPECT_EQ(m.shard.name(), fmt::format("1/{}", c.shards));
    EXPECT_NE(m.options.find("duration=1.5"), std::string::npos) << m.options;
    EXPECT_EQ(m.options.find("jobs"), std::string::npos) << m.options;
  }
}

TEST(StudyShards, MergeRefusesFoldersThatAreNotTheShardsOfOneRun) {
  const std::string jerk = "study jerk --policy " +
                           test::tiny_policy("mini-chair", PolicyType::kDit).string() +
                           " --t-exec 4 --episodes 2 --duration 1 --jobs 1";
  const fs::path dir = test::temp_dir();
  const auto run = [&](const std::string& args, const std::string& out) {
    const auto r = test::run_cli(args + " --out " + (dir / out).string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
  };
  run(jerk + " --shard 0/2", "a0");
  run(jerk + " --shard 1/2", "a1");
  run(jerk + " --shard 1/2 --seed 5", "b1");
  run(jerk, "whole");
  const auto merge_error = [&](const std::vector<std::string>& parts) {
    std::vector<fs::path> paths;
    for (const std::string& p : parts) paths.push_back(dir / p);
    try {
      merge_study_shards(dir / "merged", paths);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("merged");
  };
  EXPECT_EQ(merge_error({"a0"}), "study merge: shard 1/2 is missing");
  EXPECT_NE(merge_error({"a0", "a0"}).find("are both shard 0/2"), std::string::npos);
  const std::string seeds = merge_error({"a0", "b1"});
  EXPECT_NE(seeds.find("other options"), std::string::npos) << seeds;
  EXPECT_NE(seeds.find("seed=5"), std::string::npos) << seeds;
  EXPECT_NE(merge_error({"a0", "whole"}).find("shard 0/1 of a run in 1 parts"), std::string::npos);
  fs::create_directories(dir / "empty");
  EXPECT_NE(merge_error({"a0", "empty"}).find("study.json: cannot read"), std::string::npos);
  // a hand-edited manifest claiming two billion shards: refused, not a two-billion-entry table
  fs::create_directories(dir / "huge");
  fs::copy(dir / "a0", dir / "huge", fs::copy_options::recursive);
  std::string manifest = test::read_text(dir / "huge" / "study.json");
  manifest.replace(manifest.find("\"0/2\""), 5, "\"0/2147483647\"");
  std::ofstream(dir / "huge" / "study.json") << manifest;
  EXPECT_EQ(merge_error({"huge"}), "study merge: shard 1/2147483647 is missing");
  EXPECT_EQ(merge_error({"a1", "a0"}), "merged");
  const auto bad = test::run_cli(jerk + " --shard 1/x --out " + (dir / "x").string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.output.find("--shard \"1/x\" must be i/n"), std::string::npos) << bad.output;
}

TEST(StudyShards, AShardIsTheUnitsWithItsIndexModuloTheCount) {
  const Shard s = Shard::parse("1/3");
  EXPECT_EQ(s.name(), "1/3");
  std::vector<std::size_t> mine;
  for (std::size_t k = 0; k < 8; ++k)
    if (s.contains(k)) mine.push_back(k);
  EXPECT_EQ(mine, (std::vector<std::size_t>{1, 4, 7}));
  for (const char* bad : {"3/3", "-1/2", "1/0", "1", "a/b", "1/3x", "/3"})
    EXPECT_THROW((void)Shard::parse(bad), ConfigError) << bad;
}

}  // namespace
}  // namespace tandem
