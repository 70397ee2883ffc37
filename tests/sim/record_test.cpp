// `tandem record`, `tandem dataset info` and `tandem render` end to end.

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <regex>

#include "oracle.hpp"
#include "tandem/data/dataset.hpp"
#include "tandem/sim/population.hpp"

namespace tandem {
namespace {

TEST(Record, WritesADatasetThatH5pyReadsAndInfoSummarises) {
  const std::string dir = test::temp_dir();
  const std::string out = dir + "/demos.h5";
  const test::CliResult r = test::run_cli(
      "record --task mini-chair --episodes 3 --profiles train-1,held-out-2 --seed 4 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("3 episodes (3 successful"), std::string::npos) << r.output;
  const nlohmann::json layout = test::run_oracle({{"op", "h5_layout"}, {"path", out}});
  for (const char* key :
       {"eef_pos", "eef_quat", "gripper", "hand_left_pos", "hand_left_quat", "hand_right_pos",
        "hand_right_quat", "seat_screwdriver_pos", "back_bolts_quat"}) {
    EXPECT_EQ(layout["datasets"][std::string("data/demo_0/obs/") + key]["dtype"], "<f4") << key;
  }
  EXPECT_EQ(layout["datasets"]["data/demo_0/obs/eef_quat"]["shape"][1], 4);
  EXPECT_EQ(layout["attrs"]["data/demo_1"]["profile"], "held-out-2");
  EXPECT_EQ(layout["success_type"], "bool_");
  const Dataset dataset(out);
  const EpisodeRecord e = dataset.read("demo_0");
  EXPECT_EQ(e.profile, "train-1");
  EXPECT_TRUE(e.success);
  EXPECT_EQ(e.actions.cols(), 8);

  const test::CliResult info = test::run_cli("dataset info " + out);
  ASSERT_EQ(info.exit_code, 0) << info.output;
  EXPECT_NE(info.output.find("task mini-chair, 3 episodes at 20 Hz"), std::string::npos)
      << info.output;
  EXPECT_NE(info.output.find("successful: 3 of 3"), std::string::npos);
  EXPECT_NE(info.output.find("action leakage (T_p = 16 at 10 Hz)"), std::string::npos);

  // the split by transition adds up to the info figure; Mini-Chair's robot waits at the
  // pre-hand-over pose until the person reaches out
  const test::CliResult split = test::run_cli("dataset leakage " + out + " --t-pred 16");
  ASSERT_EQ(split.exit_code, 0) << split.output;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(info.output, m, std::regex(R"((\d+) of (\d+) waiting windows)")));
  std::smatch all;
  ASSERT_TRUE(std::regex_search(split.output, all, std::regex(R"(\nall\s+(\d+)\s+(\d+))")))
      << split.output;
  EXPECT_EQ(all[1].str(), m[2].str()) << split.output;  // waiting windows
  EXPECT_EQ(all[2].str(), m[1].str()) << split.output;  // leaking windows
  EXPECT_NE(split.output.find("wait -> "), std::string::npos) << split.output;
}

TEST(Record, CamerasAreRenderedIntoTheFile) {
  const std::string out = test::temp_dir() + "/cams.h5";
  const test::CliResult r = test::run_cli(
      "record --episodes 1 --seed 1 --cameras scene,wrist --image-size 32 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json layout = test::run_oracle({{"op", "h5_layout"}, {"path", out}});
  for (const char* key : {"data/demo_0/obs/scene_image", "data/demo_0/obs/wrist_image"}) {
    EXPECT_EQ(layout["datasets"][key]["dtype"], "|u1") << key;
    EXPECT_EQ(layout["datasets"][key]["shape"][1], 32) << key;
    EXPECT_EQ(layout["datasets"][key]["shape"][3], 3) << key;
    EXPECT_EQ(layout["datasets"][key]["shape"][0], layout["attrs"]["data/demo_0"]["num_samples"]);
  }
  // real pictures, not blank buffers
  EXPECT_GT(layout["image_std"]["scene_image"].get<double>(), 10.0);
  EXPECT_GT(layout["image_std"]["wrist_image"].get<double>(), 10.0);
}

TEST(Record, BadOptionsFailClearlyAndLeaveNoFile) {
  const std::string dir = test::temp_dir();
  struct Case {
    std::string args;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"--task chess --episodes 2",
       "tandem: error: unknown task 'chess'; known tasks: mini-chair, abstract-assembly, radio\n"},
      {"--episodes 0", "tandem: error: --episodes must be >= 1, got 0\n"},
      {"--episodes 2 --profiles train-9",
       "tandem: error: unknown collaborator profile 'train-9'; known: train-1, train-2, train-3, "
       "held-out-1, held-out-2 (or the groups 'train' and 'held-out')\n"},
      {"--episodes 1 --unnoticed-misses 1.5",
       "tandem: error: --unnoticed-misses must be a probability in [0, 1], got 1.5\n"},
      {"--episodes 1 --takeback-misses -0.1",
       "tandem: error: --takeback-misses must be a probability in [0, 1], got -0.1\n"},
      {"--episodes 1 --perturb-reclose 2",
       "tandem: error: --perturb-position / --perturb-reclose: execution noise: "
       "reclose_probability must be a probability in [0, 1], got 2\n"},
      {"--episodes 1 --perturb-position 0.5",
       "tandem: error: --perturb-position / --perturb-reclose: execution noise: position_sd "
       "must be in [0, 0.2] m, got 0.5\n"},
  };
  for (const Case& c : cases) {
    const test::CliResult r = test::run_cli("record " + c.args + " --out " + dir + "/d.h5");
    EXPECT_NE(r.exit_code, 0) << c.args;
    EXPECT_EQ(r.output, c.message) << c.args;
  }
  const test::CliResult unwritable = test::run_cli("record --episodes 1 --out /proc/nowhere/d.h5");
  EXPECT_NE(unwritable.exit_code, 0);
  EXPECT_NE(unwritable.output.find("/proc/nowhere/d.h5"), std::string::npos) << unwritable.output;
  EXPECT_TRUE(std::filesystem::is_empty(dir));  // not even a .partial file
}

TEST(Record, APopulationGivesEveryEpisodeANewPersonStoredWithTheDemo) {
  const std::string dir = test::temp_dir();
  const std::string out = dir + "/people.h5";
  const test::CliResult r =
      test::run_cli("record --episodes 2 --population new-outside --seed 3 --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const nlohmann::json layout = test::run_oracle({{"op", "h5_layout"}, {"path", out}});
  const sim::Population population = sim::population_by_name("new-outside");
  for (int i = 0; i < 2; ++i) {
    const nlohmann::json& attrs = layout["attrs"][fmt::format("data/demo_{}", i)];
    const sim::CollaboratorProfile expected = population.person(i, 3);
    EXPECT_EQ(attrs["profile"], expected.name);
    const nlohmann::json person = nlohmann::json::parse(attrs["collaborator"].get<std::string>());
    EXPECT_EQ(person["hand_height"].get<double>(), expected.hand_height);
    EXPECT_EQ(person["speed"].get<double>(), expected.speed);
    EXPECT_EQ(person["left_handed"].get<bool>(), expected.left_handed);
    EXPECT_EQ(person["work"][1].get<double>(), expected.work.high);
    // this episode's hand: the person's, varied by at most 1.5 cm
    EXPECT_NEAR(person["episode"]["hand_height"].get<double>(), expected.hand_height, 0.015);
  }
  EXPECT_NE(layout["attrs"]["data/demo_0"]["collaborator"],
            layout["attrs"]["data/demo_1"]["collaborator"]);
  // the stored parameters bring the person back: the replay matches the recording
  const test::CliResult replay =
      test::run_cli("render --dataset " + out + " --episode 1 --every 400 --image-size 32 --out " +
                    dir + "/frames");
  ASSERT_EQ(replay.exit_code, 0) << replay.output;
  EXPECT_EQ(replay.output.find("warning"), std::string::npos) << replay.output;

  // --people N: N demonstrators taking turns
  const std::string two = dir + "/two.h5";
  ASSERT_EQ(
      test::run_cli("record --episodes 3 --population new-outside --people 2 --seed 3 --out " + two)
          .exit_code,
      0);
  const Dataset turns(two);
  EXPECT_EQ(turns.read("demo_0").profile, population.person(0, 3).name);
  EXPECT_EQ(turns.read("demo_1").profile, population.person(1, 3).name);
  EXPECT_EQ(turns.read("demo_2").profile, population.person(0, 3).name);
  EXPECT_EQ(test::run_cli("record --episodes 1 --people 2 --out " + dir + "/x.h5").output,
            "tandem: error: --people needs --population\n");

  const test::CliResult unknown =
      test::run_cli("record --episodes 1 --population everyone --out " + dir + "/x.h5");
  EXPECT_EQ(unknown.output,
            "tandem: error: unknown population 'everyone'; built in: demonstrators, new-inside, "
            "new-outside (or a population file, NAME.yaml)\n");
  const test::CliResult both = test::run_cli(
      "record --episodes 1 --population new-inside --profiles train --out " + dir + "/x.h5");
  EXPECT_NE(both.exit_code, 0);
  EXPECT_NE(both.output.find("excludes"), std::string::npos) << both.output;
  EXPECT_FALSE(std::filesystem::exists(dir + "/x.h5"));
}

TEST(Render, ReplaysAnEpisodeIntoFramesAndAContactSheet) {
  const std::string dir = test::temp_dir();
  const std::string out = dir + "/demos.h5";
  ASSERT_EQ(test::run_cli("record --episodes 1 --seed 9 --out " + out).exit_code, 0);
  const test::CliResult r =
      test::run_cli("render --dataset " + out + " --episode 0 --every 40 --image-size 64 --out " +
                    dir + "/frames");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(std::filesystem::exists(dir + "/frames/contact_sheet.png"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/frames/frame_00000.png"));
  EXPECT_EQ(r.output.find("warning"), std::string::npos) << r.output;  // the replay is exact
  const test::CliResult missing =
      test::run_cli("render --dataset " + out + " --episode 5 --out " + dir + "/x");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("holds episodes 0..0"), std::string::npos) << missing.output;
}

}  // namespace
}  // namespace tandem
