// The people study: paired rollouts with the same new people for every policy, and its table's
// completion, Wilson interval and McNemar p on hand-worked outcomes.

#include "tandem/study/people_study.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/sim/population.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

TEST(PeopleStudy, EveryPolicyMeetsTheSamePeopleWithTheSameSeeds) {
  PeopleStudyConfig c;
  c.policies = {test::tiny_policy("mini-chair", PolicyType::kDit),
                test::tiny_policy("mini-chair", PolicyType::kDit, 2)};
  c.labels = {"three", "two"};
  c.population = "new-outside";
  c.episodes = 3;
  c.duration_s = 1.0;
  c.seed = 12;
  c.jobs = 2;
  const std::vector<PeopleRollout> rows = run_people_study(c);
  ASSERT_EQ(rows.size(), 6U);
  const sim::Population outside = sim::population_by_name("new-outside");
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const int k = static_cast<int>(i % 3);
    EXPECT_EQ(rows[i].policy, i < 3 ? "three" : "two");
    EXPECT_EQ(rows[i].episode, k);
    EXPECT_EQ(rows[i].seed, 12U + k);
    EXPECT_EQ(sim::profile_json(rows[i].person), sim::profile_json(outside.person(k, 12)));
    EXPECT_FALSE(rows[i].inside);
    EXPECT_NEAR(rows[i].stats.duration, 1.0, 0.06);
  }
  c.labels = {"one"};
  EXPECT_THROW(c.validate(), ConfigError);
  c.labels = {};
  c.population = "everyone";
  EXPECT_THROW(c.validate(), ConfigError);
}

TEST(PeopleStudy, TheTableComparesCompletionInPairsWithExactNumbers) {
  // A completes episodes 0-4 of 6, B only episode 5: 5 pairs A-not-B, 1 B-not-A
  std::vector<PeopleRollout> rows;
  const sim::Population inside = sim::population_by_name("new-inside");
  for (const char* policy : {"A", "B"}) {
    for (int k = 0; k < 6; ++k) {
      PeopleRollout r;
      r.policy = policy;
      r.task = "mini-chair";
      r.episode = k;
      r.seed = static_cast<std::uint64_t>(k);
      r.person = inside.person(k, 0);
      r.inside = true;
      r.stats.success = std::string(policy) == "A" ? k < 5 : k == 5;
      r.stats.progress = r.stats.success ? 1.0 : 0.5;
      r.stats.handover_collisions = std::string(policy) == "A" ? 0 : k;
      rows.push_back(r);
    }
  }
  const fs::path dir = test::temp_dir();
  write_people_study_report(dir, rows);
  const std::string summary = test::read_text(dir / "summary.md");
  const ProportionInterval a = wilson_interval(5, 6);
  EXPECT_NE(summary.find(fmt::format("| A | 6 | 5 of 6 | {:.0f}-{:.0f} % | 5 of 6 / 0 of 0 |",
                                     100 * a.low, 100 * a.high)),
            std::string::npos)
      << summary;
  // McNemar: min(5, 1) = 1 of 6 discordant pairs: 2 (1 + 6) / 64 = 0.21875
  EXPECT_NE(summary.find("| 0.219 |"), std::string::npos) << summary;
  EXPECT_NEAR(mcnemar_exact_p(5, 1), 14.0 / 64.0, 1e-12);
  for (const char* f : {"rollouts.csv", "completion.svg", "errors.svg", "people-0.svg",
                        "people-1.svg", "index.html"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  // what merge reads back writes the same files
  const fs::path again = test::temp_dir();
  write_people_study_report(again, read_people_rollouts(dir / "rollouts.csv"));
  for (const char* f : {"rollouts.csv", "summary.md", "people-1.svg"})
    EXPECT_EQ(test::read_text(again / f), test::read_text(dir / f)) << f;
}

}  // namespace
}  // namespace tandem
