// Collaborator populations: seeded draws, their documented ranges (checked against scipy's KS
// test), what the Env does with handedness and the hand-over offset, and bad population files.

#include "tandem/sim/population.hpp"

#include <gtest/gtest.h>

#include <fstream>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/sim/env.hpp"

namespace tandem::sim {
namespace {

double middle(const Range& r) { return 0.5 * (r.low + r.high); }

nlohmann::json bands_json(const Bands& b) {
  nlohmann::json out = nlohmann::json::array();
  for (const Range& r : b.bands) out.push_back({r.low, r.high});
  return out;
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

std::string write(const std::string& name, const std::string& text) {
  const std::string path = test::temp_dir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(Population, DrawsAreSeededAndDifferPerPopulationSeedAndIndex) {
  const Population demonstrators = population_by_name("demonstrators");
  const Population inside = population_by_name("new-inside");
  EXPECT_EQ(profile_json(demonstrators.person(3, 7)), profile_json(demonstrators.person(3, 7)));
  EXPECT_EQ(demonstrators.person(3, 7).name, "demonstrators-7-3");
  const double h = demonstrators.person(3, 7).hand_height;
  EXPECT_NE(demonstrators.person(3, 8).hand_height, h);
  EXPECT_NE(demonstrators.person(4, 7).hand_height, h);
  // the same ranges, other people: evaluation never meets a demonstrator
  EXPECT_NE(inside.person(3, 7).hand_height, h);
}

TEST(Population, DrawsStayInTheDocumentedBandsAndAreUniformOverThem) {
  constexpr int kDraws = 4000;
  for (const Population& population : builtin_populations()) {
    ASSERT_NO_THROW(population.validate()) << population.name;
    std::vector<double> heights, speeds, works;
    int left = 0;
    for (int i = 0; i < kDraws; ++i) {
      const CollaboratorProfile p = population.person(i, 11);
      ASSERT_TRUE(population.hand_height.contains(p.hand_height)) << p.name << " " << p.hand_height;
      ASSERT_TRUE(population.reach.contains(p.reach)) << p.name;
      ASSERT_TRUE(population.speed.contains(p.speed)) << p.name;
      ASSERT_TRUE(population.work.contains(middle(p.work))) << p.name;
      ASSERT_TRUE(population.pause.contains(middle(p.pause))) << p.name;
      ASSERT_TRUE(population.handover_offset.contains(p.handover_offset)) << p.name;
      // the per-episode ranges around the means, as documented
      EXPECT_NEAR(p.work.low, 0.7 * middle(p.work), 1e-12);
      EXPECT_NEAR(p.pause.high, 1.7 * middle(p.pause), 1e-12);
      ASSERT_TRUE(population.covers(p)) << p.name;
      heights.push_back(p.hand_height);
      speeds.push_back(p.speed);
      works.push_back(middle(p.work));
      left += p.left_handed ? 1 : 0;
    }
    const double q = population.left_handed;
    EXPECT_NEAR(left / double(kDraws), q, 4.0 * std::sqrt(q * (1 - q) / kDraws) + 1e-12)
        << population.name;
    for (const auto& [name, samples, bands] :
         {std::tuple{"hand_height", heights, population.hand_height},
          std::tuple{"speed", speeds, population.speed},
          std::tuple{"work", works, population.work}}) {
      const nlohmann::json r = test::run_oracle(
          {{"op", "kstest_bands"}, {"samples", samples}, {"bands", bands_json(bands)}});
      EXPECT_GT(r["p"].get<double>(), 1e-3)
          << population.name << " " << name << " D " << r["statistic"];
    }
  }
}

TEST(Population, NewOutsideLiesOutsideTheDemonstratorsOnEveryAxis) {
  const Population demonstrators = population_by_name("demonstrators");
  const Population outside = population_by_name("new-outside");
  for (int i = 0; i < 2000; ++i) {
    const CollaboratorProfile p = outside.person(i, 5);
    EXPECT_FALSE(demonstrators.hand_height.contains(p.hand_height)) << p.name;
    EXPECT_FALSE(demonstrators.reach.contains(p.reach)) << p.name;
    EXPECT_FALSE(demonstrators.speed.contains(p.speed)) << p.name;
    EXPECT_FALSE(demonstrators.work.contains(middle(p.work))) << p.name;
    EXPECT_FALSE(demonstrators.pause.contains(middle(p.pause))) << p.name;
    EXPECT_FALSE(demonstrators.handover_offset.contains(p.handover_offset)) << p.name;
    EXPECT_TRUE(demonstrators.covers(population_by_name("new-inside").person(i, 5)));
  }
  // both sides of the training range are drawn
  int above = 0;
  for (int i = 0; i < 200; ++i) above += outside.person(i, 5).hand_height > 0.17 ? 1 : 0;
  EXPECT_GT(above, 40);
  EXPECT_LT(above, 160);
}

TEST(Population, AFileRoundTripsThroughYaml) {
  const Population outside = population_by_name("new-outside");
  const std::string path = write("outside.yaml", outside.to_yaml());
  const Population read = population_by_name(path);
  EXPECT_EQ(read.to_yaml(), outside.to_yaml());
  EXPECT_EQ(profile_json(read.person(2, 3)), profile_json(outside.person(2, 3)));
  // one band may be written without the outer list; offset and handedness have defaults
  const Population small = load_population(write("small.yaml",
                                                 "name: tall\n"
                                                 "hand_height: [0.18, 0.20]\n"
                                                 "reach: [0.10, 0.12]\n"
                                                 "speed: [0.3, 0.4]\n"
                                                 "work: [4, 5]\n"
                                                 "pause: [1, 2]\n"));
  EXPECT_EQ(small.person(0, 0).handover_offset, 0.0);
  EXPECT_FALSE(small.person(0, 0).left_handed);
  EXPECT_GE(small.person(0, 0).hand_height, 0.18);
}

TEST(Population, BadPopulationsAreRefusedNamingTheParameter) {
  EXPECT_EQ(message_of([] { (void)population_by_name("everyone"); }),
            "unknown population 'everyone'; built in: demonstrators, new-inside, new-outside (or "
            "a population file, NAME.yaml)");
  Population p = population_by_name("demonstrators");
  p.name = "mine";
  p.speed.bands = {{0.4, 0.3}};
  EXPECT_EQ(message_of([&] { p.validate(); }),
            "population 'mine': speed band [0.4, 0.3] is reversed (low > high)");
  p.speed.bands = {};
  EXPECT_EQ(message_of([&] { p.validate(); }),
            "population 'mine': speed has no band (give [low, high] in m/s)");
  p.speed.bands = {{0.3, 0.4}, {0.35, 0.5}};
  EXPECT_EQ(message_of([&] { p.validate(); }),
            "population 'mine': speed bands [0.3, 0.4] and [0.35, 0.5] overlap");
  p.speed.bands = {{0.3, 0.4}};
  p.left_handed = 1.5;
  EXPECT_EQ(message_of([&] { p.validate(); }),
            "population 'mine': left_handed must be a fraction in [0, 1], got 1.5");
  p.left_handed = 0.0;
  p.hand_height.bands = {{0.02, 0.05}};
  p.speed.bands = {{0.5, 0.9}};
  EXPECT_EQ(message_of([&] { p.validate(); }),
            "population 'mine': the scripted teleoperator is not known to serve these people: "
            "hand_height [0.02, 0.05] (served: [0.09, 0.21] m); speed [0.5, 0.9] (served: [0.2, "
            "0.6] m/s)");

  const std::string body = "reach: [0.10, 0.12]\nspeed: [0.3, 0.4]\nwork: [4, 5]\npause: [1, 2]\n";
  const std::string missing = write("missing.yaml", "name: m\n" + body);
  EXPECT_EQ(
      message_of([&] { (void)load_population(missing); }),
      missing + ": hand_height: missing (expected [low, high] in m, or a list of such bands)");
  const std::string reversed = write("reversed.yaml", "name: r\nhand_height: [0.2, 0.1]\n" + body);
  EXPECT_EQ(message_of([&] { (void)load_population(reversed); }),
            reversed + ": population 'r': hand_height band [0.2, 0.1] is reversed (low > high)");
  const std::string word = write("word.yaml", "name: w\nhand_height: [tall, 0.1]\n" + body);
  EXPECT_EQ(message_of([&] { (void)load_population(word); }),
            word + ": hand_height: expected a number, got 'tall'");
  const std::string extra =
      write("extra.yaml", "name: e\nhand_height: [0.1, 0.12]\nheight: 2\n" + body);
  EXPECT_EQ(message_of([&] { (void)load_population(extra); }), extra + ": unknown field 'height'");
  const std::string broken = write("broken.yaml", "name: [b\n");
  EXPECT_NE(message_of([&] { (void)load_population(broken); }).find(broken + ": not valid YAML"),
            std::string::npos);
  EXPECT_EQ(message_of([] { (void)population_by_name("/nowhere/p.yaml"); }),
            "/nowhere/p.yaml: no such population file");
}

TEST(Population, ALeftHandedPersonAsksWithTheOtherHandAndTheOffsetMovesTheHandOver) {
  EnvOptions options;
  options.task = "mini-chair";
  Env env(options);
  (void)env.reset(3);
  std::vector<int> right_handed;
  for (const TaskStep& s : env.task_steps()) right_handed.push_back(s.hand);
  const double x = env.collaborator().handover_point(1).x();
  CollaboratorProfile p = options.profile;
  p.left_handed = true;
  p.handover_offset = 0.03;
  (void)env.reset(3, {.profile = p, .idle = {}});
  ASSERT_EQ(env.task_steps().size(), right_handed.size());
  for (std::size_t i = 0; i < right_handed.size(); ++i)
    EXPECT_EQ(env.task_steps()[i].hand, 1 - right_handed[i]) << "step " << i;
  EXPECT_NEAR(env.collaborator().handover_point(1).x(), x + 0.03, 1e-12);
}

}  // namespace
}  // namespace tandem::sim
