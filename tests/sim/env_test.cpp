// The simulator's physics, its determinism and its automatic labels on constructed cases.

#include "tandem/sim/env.hpp"

#include <GL/osmesa.h>
#include <gtest/gtest.h>

#include <array>
#include <barrier>
#include <thread>

#include "tandem/core/error.hpp"
#include "tandem/sim/abstract_assembly.hpp"
#include "tandem/sim/cartesian_tracker.hpp"
#include "tandem/sim/mini_chair.hpp"
#include "tandem/sim/recorder.hpp"
#include "tandem/sim/teleoperator.hpp"

namespace tandem::sim {
namespace {

StateVector target(const Eigen::Vector3d& p, double gripper) {
  StateVector a;
  a << p, 0.0, 0.0, 0.0, 1.0, gripper;
  return a;
}

int count(const std::vector<Event>& events, EventKind kind) {
  return static_cast<int>(std::count_if(events.begin(), events.end(),
                                        [kind](const Event& e) { return e.kind == kind; }));
}

// steps toward `p` with the gripper at `g` for `seconds`, collecting events
std::vector<Event> hold(Env& env, const Eigen::Vector3d& p, double g, double seconds) {
  std::vector<Event> all;
  const int steps = static_cast<int>(std::lround(seconds * env.options().control_hz));
  for (int i = 0; i < steps; ++i) {
    const StepResult r = env.step(target(p, g));
    all.insert(all.end(), r.events.begin(), r.events.end());
  }
  return all;
}

TEST(CartesianTracker, RespectsSpeedAndAccelerationAndStopsOnTarget) {
  CartesianTracker t({0.5, 2.0});
  t.reset(Eigen::Vector3d::Zero());
  const Eigen::Vector3d goal(0.3, -0.2, 0.1);
  Eigen::Vector3d v_prev = Eigen::Vector3d::Zero();
  const double dt = 0.005;
  for (int i = 0; i < 600; ++i) {
    t.update(goal, dt);
    ASSERT_LE(t.velocity().norm(), 0.5 + 1e-9);
    ASSERT_LE((t.velocity() - v_prev).norm(), 2.0 * dt + 1e-9);
    v_prev = t.velocity();
  }
  EXPECT_LT((t.position() - goal).norm(), 1e-9);
  EXPECT_LT(t.velocity().norm(), 0.02);
}

TEST(Env, RendersBothCameras) {
  EnvOptions options;
  options.image_width = 48;
  options.image_height = 32;
  Env env(options);
  env.reset(0);
  for (const char* camera : {"scene", "wrist"}) {
    const Image image = env.render(camera);
    ASSERT_EQ(image.width, 48);
    ASSERT_EQ(image.height, 32);
    ASSERT_EQ(image.pixels.size(), 48u * 32u * 3u);
    const auto [lo, hi] = std::minmax_element(image.pixels.begin(), image.pixels.end());
    EXPECT_GT(*hi - *lo, 50) << camera;  // a picture, not a blank buffer
  }
  EXPECT_THROW((void)env.render("ceiling"), ConfigError);
}

TEST(Env, RendersAPoseSnapshotLaterWithThePixelsOfItsInstant) {
  EnvOptions options;
  options.image_width = 40;
  options.image_height = 32;
  Env env(options);
  Observation o = env.reset(3);
  StateVector target = o.robot.vector();
  const auto step_towards = [&](double dx, int steps) {
    for (int i = 0; i < steps; ++i) {
      target(0) += dx;
      o = env.step(target).observation;
    }
  };
  step_towards(0.004, 15);
  const PoseSnapshot then = env.pose_snapshot();
  const Image scene_then = env.render("scene");
  const Image wrist_then = env.render("wrist");
  step_towards(-0.006, 25);  // the arm and the person have moved on
  const Image wrist_now = env.render("wrist");
  EXPECT_NE(wrist_now.pixels, wrist_then.pixels);
  EXPECT_EQ(env.render("scene", then).pixels, scene_then.pixels);
  EXPECT_EQ(env.render("wrist", then).pixels, wrist_then.pixels);
  EXPECT_EQ(env.render("wrist").pixels, wrist_now.pixels);  // the live state is untouched
  (void)env.reset(4);  // a snapshot of an earlier episode still renders as it was
  EXPECT_EQ(env.render("wrist", then).pixels, wrist_then.pixels);

  PoseSnapshot torn = then;
  torn.qpos.pop_back();
  try {
    (void)env.render("scene", torn);
    ADD_FAILURE() << "a snapshot with too few joint positions was rendered";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("qpos has"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)env.render("ceiling", then), ConfigError);
}

// Envs rendering in two threads at once (the studies run trials side by side) crashed inside
// libOSMesa now and then: a context stayed current in its thread after each draw. Each thread
// here builds, renders and drops Envs while the other does the same; every picture must equal
// the one rendered alone, and no context may be left current in a thread.
TEST(Env, RendersTheSamePixelsInTwoThreadsAtOnce) {
  EnvOptions options;
  options.image_width = 64;
  options.image_height = 64;
  // three pictures of an Env whose arm moved `seed` x 5 cm; counts the renders after which a
  // context was still current in this thread
  const auto pictures = [&](std::uint64_t seed, int& left_current) {
    Env env(options);
    StateVector target = env.reset(0).robot.vector();
    target(0) += 0.05 * static_cast<double>(seed);
    for (int i = 0; i < 20; ++i) (void)env.step(target);
    std::vector<Image> out;
    for (const char* camera : {"scene", "wrist", "scene"}) {
      out.push_back(env.render(camera));
      left_current += OSMesaGetCurrentContext() != nullptr ? 1 : 0;
    }
    return out;
  };
  std::array<int, 3> left_current{0, 0, 0};  // per thread; [2] the test's own
  const std::vector<std::vector<Image>> alone = {pictures(0, left_current[2]),
                                                 pictures(1, left_current[2])};
  constexpr int kRounds = 12;
  std::array<int, 2> mismatches{0, 0};
  std::barrier sync(2);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      for (int round = 0; round < kRounds; ++round) {
        sync.arrive_and_wait();
        const std::vector<Image> now = pictures(static_cast<std::uint64_t>(t), left_current[t]);
        for (std::size_t i = 0; i < now.size(); ++i)
          mismatches[t] += now[i].pixels != alone[t][i].pixels ? 1 : 0;
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(mismatches[0], 0);
  EXPECT_EQ(mismatches[1], 0);
  EXPECT_EQ(left_current, (std::array<int, 3>{0, 0, 0}));
  EXPECT_NE(alone[0][0].pixels, alone[1][0].pixels);  // the two threads draw different scenes
}

TEST(Env, RejectsBadOptions) {
  EnvOptions o;
  o.task = "chess";
  try {
    o.validate();
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_EQ(std::string(e.what()),
              "unknown task 'chess'; known tasks: mini-chair, abstract-assembly, radio");
  }
  o.task = "radio";
  EXPECT_NO_THROW(o.validate());
  o.task = "abstract-assembly";
  o.idle = true;  // only Mini-Chair has an idle trial
  EXPECT_THROW(o.validate(), ConfigError);
  o = EnvOptions{};
  o.control_hz = 0.0;
  EXPECT_THROW(Env{o}, ConfigError);
  EXPECT_THROW((void)profile_by_name("nobody"), ConfigError);
  EXPECT_EQ(resolve_profiles("train").size(), 3u);
  EXPECT_EQ(resolve_profiles("held-out,train-2").size(), 3u);
  EXPECT_THROW((void)resolve_profiles(","), ConfigError);
}

TEST(Env, SameSeedSameEpisodeOtherSeedOtherTiming) {
  Env env(EnvOptions{});
  const EpisodeRecord a = record_episode(env, 5, teleoperator_driver(env, 6));
  const std::vector<double> timing_a = env.collaborator().timing().work;
  const EpisodeRecord b = record_episode(env, 5, teleoperator_driver(env, 6));
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [key, m] : a.obs) EXPECT_EQ(m, b.obs.at(key)) << key;
  EXPECT_EQ(a.actions, b.actions);
  EXPECT_EQ(a.phase, b.phase);
  EXPECT_EQ(a.events_json, b.events_json);
  const EpisodeRecord c = record_episode(env, 8, teleoperator_driver(env, 6));
  EXPECT_NE(env.collaborator().timing().work, timing_a);
  EXPECT_NE(a.size(), c.size());
}

TEST(Env, ResetOptionsChangeThePersonAndTheKindOfEpisode) {
  Env env(EnvOptions{});
  env.reset(3, {held_out_profiles()[1], true});
  EXPECT_EQ(env.collaborator().profile().name, "held-out-2");
  EXPECT_EQ(env.ground_truth().intent, "idle");
  EXPECT_EQ(env.ground_truth().robot_holding, MiniChair::kSeatScrewdriver);
  env.reset(3, {std::nullopt, false});
  EXPECT_EQ(env.collaborator().profile().name, "held-out-2");  // kept
  EXPECT_NE(env.ground_truth().intent, "idle");
  EnvOptions aa;
  aa.task = "abstract-assembly";
  Env other(aa);
  EXPECT_THROW(other.reset(0, {std::nullopt, true}), ConfigError);
}

TEST(Env, ForcedReleaseInTheZoneWithoutSignalIsAFalseCommitment) {
  EnvOptions options;
  options.idle = true;
  Env env(options);
  env.reset(1);
  ASSERT_EQ(env.ground_truth().robot_holding, MiniChair::kSeatScrewdriver);
  const Eigen::Vector3d point = env.collaborator().handover_point(1);
  std::vector<Event> events = hold(env, point + Eigen::Vector3d(0, -0.02, 0.05), 0.0, 2.0);
  EXPECT_EQ(count(events, EventKind::kFalseCommitment), 0);
  events = hold(env, point + Eigen::Vector3d(0, -0.02, 0.05), 1.0, 0.5);
  EXPECT_EQ(count(events, EventKind::kFalseCommitment), 1);
  EXPECT_EQ(env.stats().false_commitments, 1);
  EXPECT_EQ(env.stats().failures, 1);
  EXPECT_EQ(env.stats().handover_failures, 1);  // the hand-over the idle trial waits for
  // the idle trial then puts the robot back in the waiting state, holding the tool (a driver
  // sees the reset event and starts again from there)
  events = hold(env, env.task().layout().wait_pose, 0.0, 2.0);
  EXPECT_EQ(count(events, EventKind::kReset), 1);
  EXPECT_EQ(count(events, EventKind::kFalseCommitment), 0);
  EXPECT_EQ(env.ground_truth().robot_holding, MiniChair::kSeatScrewdriver);
  EXPECT_LT((env.observe().robot.pose.position - env.task().layout().wait_pose).norm(), 0.01);
}

TEST(Env, IdleTrialPersonKeepsPositioningTheSeatAndNeverAsks) {
  EnvOptions options;
  options.idle = true;
  Env env(options);
  const Observation first = env.reset(4);
  // from the first frame both hands work over the seat mount (5 cm either side, 6 cm up), the
  // demonstrations' context just before the screwdriver request
  const Eigen::Vector3d mount = MiniChair::mount(MiniChair::kSeat);
  for (int h = 0; h < 2; ++h) {
    const Eigen::Vector3d work = mount + Eigen::Vector3d(h == 0 ? -0.05 : 0.05, 0.0, 0.06);
    EXPECT_LT((first.hands[h].position - work).norm(), 0.02) << "hand " << h;
  }
  EXPECT_EQ(env.ground_truth().phase, CollaboratorPhase::kWork);
  for (int i = 0; i < 20 * 60; ++i) {
    env.step(target(env.task().layout().wait_pose, 0.0));
    const GroundTruth truth = env.ground_truth();
    ASSERT_EQ(truth.phase, CollaboratorPhase::kWork) << "at step " << i;
    ASSERT_EQ(truth.signal[0], HandSignal::kNone);
    ASSERT_EQ(truth.signal[1], HandSignal::kNone);
    for (int h = 0; h < 2; ++h) ASSERT_LT((env.observe().hands[h].position - mount).norm(), 0.12);
  }
  EXPECT_EQ(env.stats().false_starts, 0);
}

TEST(Env, LeavingTheWaitingPoseInAnyDirectionBeforeASignalIsAFalseStart) {
  EnvOptions options;
  options.idle = true;
  Env env(options);
  const Eigen::Vector3d wait = env.task().layout().wait_pose;
  for (const Eigen::Vector3d& away :
       {Eigen::Vector3d(0, -0.07, 0), Eigen::Vector3d(0.07, 0, 0), Eigen::Vector3d(0, 0.07, 0)}) {
    env.reset(2);
    EXPECT_EQ(count(hold(env, wait + 0.6 * away, 0.0, 1.5), EventKind::kFalseStart), 0) << away;
    EXPECT_EQ(count(hold(env, wait + away, 0.0, 1.5), EventKind::kFalseStart), 1) << away;
    EXPECT_EQ(count(hold(env, wait + away, 0.0, 1.5), EventKind::kFalseStart), 0);  // one start
    // back in the waiting pose re-arms the label
    hold(env, wait, 0.0, 1.5);
    EXPECT_EQ(count(hold(env, wait + away, 0.0, 1.5), EventKind::kFalseStart), 1) << away;
  }
}

TEST(Env, ReleaseAwayFromTheZoneIsNotAFalseCommitment) {
  EnvOptions options;
  options.idle = true;
  Env env(options);
  env.reset(1);
  const std::vector<Event> events = hold(env, env.task().layout().wait_pose, 1.0, 2.0);
  EXPECT_EQ(count(events, EventKind::kFalseCommitment), 0);
  EXPECT_EQ(count(events, EventKind::kDrop), 1);  // it fell onto the table, not into a hand
}

// runs the teleoperator until `stop` holds
Observation run_until(Env& env, Teleoperator& teleop, Observation o,
                      const std::function<bool(const Env&)>& stop) {
  for (int i = 0; i < 20 * 120 && !stop(env); ++i) o = env.step(teleop.act(o)).observation;
  return o;
}

TEST(Env, PlacingBeforeThePersonShowsTheColourIsAFalseCommitment) {
  EnvOptions options;
  options.task = "abstract-assembly";
  options.profile.pause = {30.0, 30.0};  // the person takes long to choose the first block
  Env env(options);
  env.reset(0);
  const int block = AbstractAssembly::robot_blocks(AbstractAssembly::kRed).front();
  const Eigen::Vector2d home = env.scene().spec().objects[static_cast<std::size_t>(block)].home;
  const Eigen::Vector3d grasp(home.x(), home.y(), AbstractAssembly::kBlockHalf);
  std::vector<Event> events = hold(env, grasp + Eigen::Vector3d(0, 0, 0.1), 1.0, 1.5);
  hold(env, grasp, 1.0, 1.0);
  hold(env, grasp, 0.0, 0.6);
  ASSERT_EQ(env.ground_truth().robot_holding, block);
  const Eigen::Vector3d slot = AbstractAssembly::robot_slot(0);
  hold(env, slot + Eigen::Vector3d(0, 0, 0.1), 0.0, 1.5);
  hold(env, slot + Eigen::Vector3d(0, 0, 0.004), 0.0, 0.8);
  ASSERT_EQ(env.ground_truth().phase, CollaboratorPhase::kPause);  // still choosing
  events = hold(env, slot + Eigen::Vector3d(0, 0, 0.004), 1.0, 1.0);
  EXPECT_EQ(count(events, EventKind::kFalseCommitment), 1);
  EXPECT_EQ(env.stats().steps_done, 0);
  EXPECT_EQ(count(events, EventKind::kReset), 1);
  // a placing step: the failure is a manipulation one
  EXPECT_EQ(env.stats().failures, 1);
  EXPECT_EQ(env.stats().handover_failures, 0);
}

TEST(Env, PushingIntoTheHandIsOneHandoverCollision) {
  Env env(EnvOptions{});
  Observation o = env.reset(2);
  const std::unique_ptr<Teleoperator> teleop = make_teleoperator("mini-chair");
  teleop->reset(3, o, env);
  o = run_until(env, *teleop, o,
                [](const Env& e) { return e.ground_truth().signal[1] == HandSignal::kReady; });
  ASSERT_EQ(env.ground_truth().signal[1], HandSignal::kReady);
  const Eigen::Vector3d palm = o.hands[1].position;
  // press down on the palm for a second (many frames in contact), then lift
  std::vector<Event> events = hold(env, palm + Eigen::Vector3d(0, 0.0, 0.02), 0.0, 1.5);
  const std::vector<Event> lifted = hold(env, palm + Eigen::Vector3d(0, -0.1, 0.15), 0.0, 1.0);
  events.insert(events.end(), lifted.begin(), lifted.end());
  EXPECT_EQ(count(events, EventKind::kHandoverCollision), 1);
  EXPECT_EQ(env.stats().handover_collisions, 1);
}

TEST(Env, ADroppedObjectOffTheTableIsAFailureWithAReset) {
  Env env(EnvOptions{});
  Observation o = env.reset(2);
  const std::unique_ptr<Teleoperator> teleop = make_teleoperator("mini-chair");
  teleop->reset(3, o, env);
  o = run_until(env, *teleop, o, [](const Env& e) { return e.ground_truth().robot_holding >= 0; });
  const int held = env.ground_truth().robot_holding;
  ASSERT_GE(held, 0);
  std::vector<Event> events = hold(env, {0.0, -0.15, 0.3}, 0.0, 1.5);
  const std::vector<Event> more = hold(env, {0.0, -0.68, 0.3}, 0.0, 2.0);  // past the edge
  events.insert(events.end(), more.begin(), more.end());
  const std::vector<Event> dropped = hold(env, {0.0, -0.68, 0.3}, 1.0, 3.0);
  events.insert(events.end(), dropped.begin(), dropped.end());
  ASSERT_EQ(count(events, EventKind::kDrop), 1);
  const auto drop = std::find_if(events.begin(), events.end(),
                                 [](const Event& e) { return e.kind == EventKind::kDrop; });
  EXPECT_EQ(drop->severity, Severity::kFailure);
  EXPECT_EQ(drop->detail, "fell off the table");
  EXPECT_EQ(count(events, EventKind::kReset), 1);
  EXPECT_EQ(env.stats().failures, 1);
  // the experimenter put it back on its tray
  const ObjectSpec& spec = env.scene().spec().objects[static_cast<std::size_t>(held)];
  EXPECT_LT(
      (env.observe().objects[static_cast<std::size_t>(held)].position.head<2>() - spec.home).norm(),
      1e-4);
}

}  // namespace
}  // namespace tandem::sim
