// Perturbed demonstrations (DART): the executed offset is the Ornstein-Uhlenbeck process it
// claims to be, the gripper closes again only after a hand-over, and a perturbed recording keeps
// the teleoperator's own commands as its actions.

#include "tandem/sim/execution_noise.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <nlohmann/json.hpp>
#include <tuple>
#include <vector>

#include "tandem/core/error.hpp"
#include "tandem/sim/recorder.hpp"

namespace tandem::sim {
namespace {

constexpr double kDt = 0.05;  // the simulator's 20 Hz control rate

Observation observation_at(double t) {
  Observation o;
  o.time = t;
  return o;
}

// a command `speed` m/s along x at time t
StateVector command(double gripper, double t = 0.0, double speed = 0.0) {
  StateVector c;
  c << speed * t, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0, gripper;
  return c;
}

// executed minus commanded position for n steps of a command moving at `speed`
std::vector<Eigen::Vector3d> offsets(double speed, int n) {
  ExecutionNoise noise({.position_sd = 0.02, .time_constant = 1.0, .full_offset_speed = 0.1}, 3);
  std::vector<Eigen::Vector3d> out;
  for (int i = 0; i < n; ++i) {
    const StateVector c = command(1.0, i * kDt, speed);
    const StateVector e = noise.perturb(c, observation_at(i * kDt), {});
    out.push_back(e.head<3>() - c.head<3>());
    EXPECT_EQ(e.tail<5>(), c.tail<5>());  // orientation and gripper untouched
  }
  return out;
}

TEST(ExecutionNoise, OffsetIsAnOrnsteinUhlenbeckProcessOfTheConfiguredSpread) {
  const int n = 200000;  // 10 000 s: ~5000 independent samples of a 1 s process
  const std::vector<Eigen::Vector3d> drift = offsets(0.2, n);  // above full_offset_speed
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& v : drift) mean += v / n;
  Eigen::Vector3d var = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& v : drift) var += (v - mean).cwiseAbs2() / n;
  // analytic stationary spread: sd in x and y, half of it in z (relative error ~1 % here)
  EXPECT_NEAR(std::sqrt(var.x()), 0.02, 0.0008);
  EXPECT_NEAR(std::sqrt(var.y()), 0.02, 0.0008);
  EXPECT_NEAR(std::sqrt(var.z()), 0.01, 0.0004);
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 0.002);
  // autocorrelation exp(-lag / tau): 0.368 one time constant (20 steps) apart (the estimate's sd
  // ~0.01), 0.951 one step apart (~0.001)
  for (const auto& [lag, expected, tolerance] :
       {std::tuple{20, std::exp(-1.0), 0.03}, std::tuple{1, std::exp(-0.05), 0.004}}) {
    double c = 0.0;
    for (int i = lag; i < n; ++i) c += (drift[i].x() - mean.x()) * (drift[i - lag].x() - mean.x());
    EXPECT_NEAR(c / (n - lag) / var.x(), expected, tolerance) << "lag " << lag;
  }
}

TEST(ExecutionNoise, OffsetFadesWithTheCommandsSpeedAndVanishesWhereItStandsStill) {
  const std::vector<Eigen::Vector3d> full = offsets(0.2, 400);
  const std::vector<Eigen::Vector3d> half = offsets(0.05, 400);  // half of full_offset_speed
  const std::vector<Eigen::Vector3d> still = offsets(0.0, 400);
  for (int i = 1; i < 400; ++i) {
    EXPECT_NEAR((half[i] - 0.5 * full[i]).norm(), 0.0, 1e-12) << i;
    EXPECT_EQ(still[i], Eigen::Vector3d::Zero()) << i;
  }
  EXPECT_GT(full[399].norm(), 0.0);
}

// the executed gripper around a hand-over at t = 1 s (the command opens then), whose event comes
// with the next observation; `command_at` is the commanded gripper over time
std::vector<double> executed_gripper(double probability, EventKind kind,
                                     const std::function<double(double)>& command_at) {
  ExecutionNoise noise({.reclose_probability = probability}, 11);
  std::vector<double> g;
  for (int i = 0; i < 100; ++i) {
    const double t = i * kDt;
    std::vector<Event> events(i == 21 ? 1 : 0);
    for (Event& e : events) {
      e.time = 1.0;
      e.kind = kind;
    }
    const StateVector e = noise.perturb(command(command_at(t)), observation_at(t), events);
    EXPECT_EQ(e.head<3>(), command(0.0).head<3>());  // no position noise configured
    g.push_back(e[kGripper]);
  }
  return g;
}

double opens_at_one_second(double t) { return t < 1.0 - 1e-9 ? 0.0 : 1.0; }

TEST(ExecutionNoise, ClosesAgainAfterAHandOverWhileTheCommandStaysOpen) {
  const std::vector<double> g = executed_gripper(1.0, EventKind::kHandover, opens_at_one_second);
  int first = -1;
  int last = -1;
  for (int i = 20; i < 100; ++i) {
    if (g[i] < 0.5) {
      if (first < 0) first = i;
      last = i;
    }
  }
  ASSERT_GE(first, 0) << "never closed again";
  for (int i = first; i <= last; ++i) EXPECT_EQ(g[i], 0.0) << "one closed stretch, t " << i * kDt;
  for (int i = 0; i < 20; ++i) EXPECT_EQ(g[i], 0.0);      // commanded closed: unchanged
  for (int i = 20; i < first; ++i) EXPECT_EQ(g[i], 1.0);  // the release itself happens
  // open 0.2-0.5 s after the hand-over, then closed 0.3-1.0 s (one 50 ms step of rounding)
  EXPECT_GE(first * kDt - 1.0, 0.2 - kDt);
  EXPECT_LE(first * kDt - 1.0, 0.5 + kDt);
  EXPECT_GE((last - first + 1) * kDt, 0.3 - kDt);
  EXPECT_LE((last - first + 1) * kDt, 1.0 + kDt);
  EXPECT_EQ(g.back(), 1.0);

  const auto as_commanded = [](const std::vector<double>& gripper,
                               const std::function<double(double)>& command_at) {
    for (int i = 0; i < 100; ++i) {
      if (gripper[i] != command_at(i * kDt)) return false;
    }
    return true;
  };
  // another event, chance 0, or a new grasp before the window opens: the command itself
  EXPECT_TRUE(as_commanded(executed_gripper(1.0, EventKind::kStepDone, opens_at_one_second),
                           opens_at_one_second));
  EXPECT_TRUE(as_commanded(executed_gripper(0.0, EventKind::kHandover, opens_at_one_second),
                           opens_at_one_second));
  const auto closes_again_at_once = [](double t) {
    return t >= 1.0 - 1e-9 && (t < 1.1 - 1e-9 || t >= 1.15 - 1e-9) ? 1.0 : 0.0;
  };
  EXPECT_TRUE(as_commanded(executed_gripper(1.0, EventKind::kHandover, closes_again_at_once),
                           closes_again_at_once));
}

TEST(ExecutionNoise, RefusesBadSettings) {
  const auto message = [](const ExecutionNoiseConfig& c) {
    try {
      c.validate();
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message({.position_sd = -0.01}),
            "execution noise: position_sd must be in [0, 0.2] m, got -0.01");
  EXPECT_EQ(message({.position_sd = NAN}),
            "execution noise: position_sd must be in [0, 0.2] m, got nan");
  EXPECT_EQ(message({.time_constant = 0.0}),
            "execution noise: time_constant must be in (0, 60] s, got 0");
  EXPECT_EQ(message({.reclose_probability = 1.5}),
            "execution noise: reclose_probability must be a probability in [0, 1], got 1.5");
  EXPECT_EQ(message({.reclose_for = {1.0, 0.5}}),
            "execution noise: reclose_for must be 0 <= low <= high <= 60 s, got [1, 0.5]");
  EXPECT_EQ(message({}), "accepted");
  EXPECT_THROW(ExecutionNoise({.time_constant = -1.0}, 1), ConfigError);
}

TEST(ExecutionNoise, PerturbedDemosRecordTheTeleoperatorsCommandsAndStillComplete) {
  EnvOptions options;
  Env env(options);
  for (const std::uint64_t seed : {5ULL, 6ULL}) {
    const ExecutionNoiseConfig config{.position_sd = 0.015, .reclose_probability = 1.0};
    ExecutionNoise noise(config, seed + 3);
    const EpisodeRecord r =
        record_episode(env, seed, teleoperator_driver(env, seed + 1), nullptr, {}, {}, &noise);
    EXPECT_TRUE(r.success) << "seed " << seed;
    ASSERT_EQ(r.info.count("executed_action"), 1U);
    const FrameMatrix& executed = r.info.at("executed_action");
    ASSERT_EQ(executed.rows(), r.actions.rows());
    // the recorded actions are the teleoperator's: the executed ones differ by the offset (in
    // transit only: ~0.55 sd over a whole episode, docs/simulator.md), half of it in z
    const Eigen::MatrixXf offset = executed.leftCols(3) - r.actions.leftCols(3);
    const Eigen::RowVectorXf rms = offset.cwiseAbs2().colwise().mean().cwiseSqrt();
    EXPECT_GT(rms.x(), 0.3 * config.position_sd) << "seed " << seed;
    EXPECT_LT(rms.x(), 1.0 * config.position_sd) << "seed " << seed;
    EXPECT_NEAR(rms.z() / rms.x(), 0.5, 0.15) << "seed " << seed;
    // every hand-over is followed by one closing the dataset never shows
    int reclosings = 0;
    for (Eigen::Index i = 1; i < executed.rows(); ++i) {
      const bool closed_now = executed(i, kGripper) < 0.5 && r.actions(i, kGripper) >= 0.5;
      const bool closed_before =
          executed(i - 1, kGripper) < 0.5 && r.actions(i - 1, kGripper) >= 0.5;
      reclosings += closed_now && !closed_before ? 1 : 0;
    }
    int handovers = 0;
    for (const nlohmann::json& e : nlohmann::json::parse(r.events_json)) {
      handovers += e["kind"] == "handover" ? 1 : 0;
    }
    EXPECT_GE(handovers, 4) << "seed " << seed;
    EXPECT_EQ(reclosings, handovers) << "seed " << seed;
  }
}

TEST(ExecutionNoise, AnInactiveConfigRecordsWhatNoPerturbationRecords) {
  EnvOptions options;
  Env env(options);
  ExecutionNoise none({}, 9);
  const EpisodeRecord plain = record_episode(env, 4, teleoperator_driver(env, 5));
  const EpisodeRecord zero =
      record_episode(env, 4, teleoperator_driver(env, 5), nullptr, {}, {}, &none);
  EXPECT_EQ(zero.actions, plain.actions);
  EXPECT_EQ(zero.info.at("executed_action"), plain.actions);
  EXPECT_EQ(zero.obs.at("eef_pos"), plain.obs.at("eef_pos"));
}

}  // namespace
}  // namespace tandem::sim
