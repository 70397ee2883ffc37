// The steering video: what is drawn for each query, and the whole page (two tiny-policy idle
// trials) as headless Chromium plays it.

#include "tandem/study/steering_video.hpp"

#include <gtest/gtest.h>

#include "oracle.hpp"
#include "study/tiny_policy.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/error.hpp"

namespace tandem {
namespace {

namespace fs = std::filesystem;

// delta chunks along +x whose step is drawn from the generator, with `particles` other chunks
// (along +y) when asked
class DrawnPolicy final : public ChunkPolicy {
 public:
  explicit DrawnPolicy(int particles) : particles_(particles) {}
  [[nodiscard]] ActionMask mask() const override { return ActionMask::delta_position(); }
  [[nodiscard]] int horizon() const override { return 4; }
  ChunkDecision decide(const std::deque<ObservationFrame>&, const ChunkContext&,
                       Rng& rng) override {
    ++calls;
    ChunkDecision d;
    d.chunk = ramp(kX, rng.uniform());
    for (int k = 0; k < particles_; ++k) d.particles.push_back(ramp(kY, 0.1 * (k + 1)));
    return d;
  }
  int calls = 0;

 private:
  static ActionChunk ramp(int axis, double step) {
    ActionChunk c = ActionChunk::Zero(4, kStateDim);
    for (int h = 0; h < 4; ++h) {
      c(h, axis) = step * (h + 1);
      c(h, kQw) = 1.0;
    }
    return c;
  }
  int particles_;
};

std::deque<ObservationFrame> at(const Eigen::Vector3d& p) {
  ObservationFrame f;
  f.robot.pose.position = p;
  return {f};
}

TEST(SteeringVideo, ShowsTheCommandedChunkAndTheOnesItWasChosenAmong) {
  const Eigen::Vector3d robot(0.1, -0.2, 0.3);
  // unsteered: the trial's own decision, unchanged, and 2 more samples from the display's
  // generator
  DrawnPolicy plain(0);
  ShowingPolicy shown(plain, 3, 7);
  Rng trial(5), same(5);
  const ChunkDecision d = shown.decide(at(robot), {}, trial);
  const double step = same.uniform();
  EXPECT_NEAR(d.chunk(3, kX), 4 * step, 1e-15);  // the trial's generator drew it
  EXPECT_EQ(plain.calls, 3);
  ASSERT_EQ(shown.latest().candidates.size(), 3U);
  EXPECT_EQ(shown.latest().candidates[0], shown.latest().commanded);
  EXPECT_NEAR(shown.latest().commanded(3, 0), robot.x() + 4 * step, 1e-12);  // absolute
  EXPECT_NEAR(shown.latest().commanded(3, 1), robot.y(), 1e-12);
  EXPECT_NE(shown.latest().candidates[1], shown.latest().candidates[2]);
  // steered: the policy's particles, no extra queries
  DrawnPolicy steered(2);
  ShowingPolicy shown_steered(steered, 3, 7);
  (void)shown_steered.decide(at(robot), {}, trial);
  EXPECT_EQ(steered.calls, 1);
  ASSERT_EQ(shown_steered.latest().candidates.size(), 2U);
  EXPECT_NEAR(shown_steered.latest().candidates[1](2, 1), robot.y() + 0.2 * 3, 1e-12);

  // markers: the basin, 3 segments per candidate, 3 thick segments and an end ball
  Basins basins(0.05, {Basin{Eigen::Vector3d(0.1, -0.2, 0.25), 0.04, 10},
                       Basin{Eigen::Vector3d(0.5, 0.5, 0.25), 0.08, 10}});
  const std::vector<sim::Marker> m = steering_markers(shown.latest(), basins, robot);
  ASSERT_EQ(m.size(), 1U + 3U * 3U + 3U + 1U);
  EXPECT_EQ(m[0].shape, sim::Marker::Shape::kSphere);
  EXPECT_EQ(m[0].radius, 0.04);  // the nearest basin, at its R_j
  EXPECT_EQ(m[1].shape, sim::Marker::Shape::kSegment);
  EXPECT_EQ(m.back().from, shown.latest().commanded.row(3).transpose());
  EXPECT_GT(m.back().radius, m[1].radius);
}

TEST(SteeringVideo, WritesAVideoChromiumPlaysWithBothTrialsSideBySide) {
  SteeringVideoConfig c;
  c.policy = test::tiny_policy("mini-chair", PolicyType::kDit);
  c.basins = test::tiny_basins();
  c.duration_s = 2.0;
  c.t_exec = 8;  // the tiny policy's T_p
  c.particles = 4;
  c.width = 160;
  c.height = 120;
  c.fps = 5;
  const fs::path out(test::temp_dir());
  const std::vector<SteeringVideoTrial> trials = write_steering_video(c, out);
  ASSERT_EQ(trials.size(), 2U);
  EXPECT_EQ(trials[0].condition, "speed");
  EXPECT_EQ(trials[1].condition, "speed+steer+pull");
  for (const SteeringVideoTrial& t : trials) {
    EXPECT_EQ(t.frames, 10) << t.condition;  // 2 s at 5 fps
    EXPECT_GT(t.chunks, 0) << t.condition;
  }
  const CsvRecords csv =
      read_csv_records(out / "trials.csv",
                       {"condition", "seed", "drift_m", "false_commitments", "chunks", "frames"});
  ASSERT_EQ(csv.rows.size(), 2U);
  EXPECT_NEAR(csv.number(1, 2), trials[1].drift_m, 1e-12);
  for (const char* f : {"steering.webm", "poster.png", "index.html", "summary.md"})
    EXPECT_TRUE(fs::exists(out / f)) << f;

  const nlohmann::json answer =
      test::run_python_json(TANDEM_RENDER_REPORT, {{"pages", {(out / "index.html").string()}}},
                            "is Debian's chromium installed? run scripts/install-deps");
  const nlohmann::json& page = answer["pages"][0];
  ASSERT_FALSE(page["result"].is_null()) << page.dump(2);
  EXPECT_EQ(page["console"].size(), 0U) << page["console"].dump(2);
  ASSERT_EQ(page["result"]["videos"].size(), 1U) << page.dump(2);
  const nlohmann::json& video = page["result"]["videos"][0];
  EXPECT_EQ(video["id"], "steering-video");
  EXPECT_EQ(video["error"], 0) << video.dump();
  EXPECT_GE(video["ready"].get<int>(), 2) << video.dump();
  EXPECT_EQ(video["width"], 320) << video.dump();  // the two halves
  EXPECT_EQ(video["height"], 120) << video.dump();
  EXPECT_NEAR(video["duration"].get<double>(), 2.0, 0.02) << video.dump();  // 10 frames of 0.2 s
  EXPECT_GT(video["spread"].get<int>(), 50) << video.dump();  // a picture, not a blank frame

  c.width = 161;
  EXPECT_THROW((void)write_steering_video(c, out), ConfigError);
  c.width = 160;
  c.basins.clear();
  EXPECT_THROW((void)write_steering_video(c, out), ConfigError);
}

}  // namespace
}  // namespace tandem
