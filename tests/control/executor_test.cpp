#include "tandem/control/executor.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "tandem/core/error.hpp"
#include "tandem/core/random.hpp"

namespace tandem {
namespace {

RobotState at(double x) {
  RobotState s;
  s.pose.position = {x, 0.0, 0.3};
  return s;
}

// a delta-position chunk moving `step` per action along x, starting with the given offset
ActionChunk ramp(int t_p, double first_offset, double step = 0.01) {
  ActionChunk c = ActionChunk::Zero(t_p, kStateDim);
  for (int h = 0; h < t_p; ++h) {
    c(h, kX) = first_offset + step * h;
    c(h, kQw) = 1.0;
    c(h, kGripper) = 1.0;
  }
  return c;
}

ExecutorConfig config(int t_a) {
  ExecutorConfig c;
  c.t_pred = 16;
  c.t_exec = t_a;
  return c;
}

TEST(ExecutorConfig, ValidatesEveryField) {
  EXPECT_NO_THROW(config(8).validate());
  ExecutorConfig c = config(17);
  EXPECT_THROW(c.validate(), ConfigError);
  c = config(8);
  c.max_truncation = 0;
  EXPECT_THROW(c.validate(), ConfigError);
  c = config(8);
  c.speed = 0.0;
  EXPECT_THROW(c.validate(), ConfigError);
  c = config(8);
  c.latency_s = -0.1;
  EXPECT_THROW(c.validate(), ConfigError);
  c = config(8);
  c.speed = 1.5;
  EXPECT_DOUBLE_EQ(c.control_period(), 1.0 / 15.0);
}

TEST(Executor, BlockingRunsTaActionsThenAlignsTheNextChunk) {
  Executor ex(config(4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  EXPECT_TRUE(ex.needs_chunk());
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.0);
  EXPECT_FALSE(ex.needs_chunk());
  std::vector<double> xs;
  double t = 0.0;
  for (int i = 0; i < 4; ++i, t += 0.1) {
    const ExecutorStep s = ex.step(at(0.4), t);
    EXPECT_EQ(s.aligned_start.has_value(), i == 0);
    if (i == 0) {
      EXPECT_EQ(*s.aligned_start, 1);  // the first chunk is not aligned
    }
    EXPECT_EQ(s.step_in_chunk, i + 1);
    xs.push_back(s.command[kX]);
  }
  EXPECT_NEAR(xs[3], 0.44, 1e-12);
  EXPECT_TRUE(ex.needs_chunk());
  // the robot lagged: observed at 0.42 when the next chunk was predicted, so the chunk's
  // absolute targets are 0.43, 0.44, 0.45, ... and the last command was 0.44 -> t_s* = 2
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.42), t);
  const ExecutorStep s = ex.step(at(0.43), t);
  ASSERT_TRUE(s.aligned_start.has_value());
  EXPECT_EQ(*s.aligned_start, 2);
  EXPECT_EQ(s.chunk, 1);
  EXPECT_NEAR(s.command[kX], 0.44, 1e-12);
  // T_a - t_s* + 1 = 3 actions from this chunk, then it asks again
  (void)ex.step(at(0.44), t + 0.1);
  (void)ex.step(at(0.45), t + 0.2);
  EXPECT_TRUE(ex.needs_chunk());
  EXPECT_EQ(ex.chunks_executed(), 2);
}

TEST(Executor, WithoutAlignmentEveryChunkStartsAtItsFirstAction) {
  ExecutorConfig c = config(4);
  c.align = false;
  Executor ex(c, SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  for (int chunk = 0; chunk < 2; ++chunk) {
    ex.submit(ramp(16, 0.0), ActionMask::delta_position(), at(0.4), 0.0);
    EXPECT_EQ(*ex.step(at(0.4), 0.0).aligned_start, 1);
    for (int i = 1; i < 4; ++i) (void)ex.step(at(0.4), 0.0);
  }
}

TEST(Executor, BlockingHoldsWhileTheChunkIsComputed) {
  Executor ex(config(4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.25);  // 250 ms latency
  for (double t : {0.0, 0.1, 0.2}) {
    const ExecutorStep s = ex.step(at(0.4), t);
    EXPECT_TRUE(s.holding);
    EXPECT_NEAR(s.command[kX], 0.4, 1e-15);
  }
  EXPECT_FALSE(ex.step(at(0.4), 0.3).holding);
}

TEST(Executor, AsyncRequestsEarlySoTheChunkArrivesAsTheOldOneEnds) {
  ExecutorConfig c = config(8);
  c.mode = InferenceMode::kAsync;
  c.latency_s = 0.25;  // 2.5 control periods at 10 Hz
  Executor ex(c, SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  int holds = 0;
  std::vector<int> request_ticks;
  for (int tick = 0; tick < 60; ++tick) {
    const double now = 0.1 * tick;
    if (ex.needs_chunk()) {
      request_ticks.push_back(tick);
      ex.submit(ramp(16, 0.0), ActionMask::delta_position(), at(0.4), now + c.latency_s);
    }
    const ExecutorStep s = ex.step(at(0.4), now);
    if (s.holding) ++holds;
  }
  // only the very first chunk makes the robot wait (ticks 0, 1, 2); afterwards a request goes
  // out with 3 actions left (0.3 s >= 0.25 s) and the new chunk is ready when they are used up
  EXPECT_EQ(holds, 3);
  ASSERT_GE(request_ticks.size(), 3u);
  EXPECT_EQ(request_ticks[0], 0);
  // first chunk installed at tick 3, 8 actions: ticks 3..10; request with 3 left = tick 8
  EXPECT_EQ(request_ticks[1], 8);
}

TEST(Executor, AsyncLatencyOfWholePeriodsNeverStallsAfterTheFirstChunk) {
  // a chunk that holds still aligns at t_s = 1, so every chunk runs all T_a = 8 actions and any
  // latency below 8 periods can be hidden
  for (const int periods : {1, 2, 3, 5, 7}) {
    ExecutorConfig c = config(8);
    c.mode = InferenceMode::kAsync;
    c.latency_s = 0.1 * periods;
    Executor ex(c, SafetyLimits{});
    ex.reset(at(0.4), 0.0);
    int holds = 0;
    for (int tick = 0; tick < 400; ++tick) {
      const double now = 0.1 * tick;
      if (ex.needs_chunk()) {
        ex.submit(ramp(16, 0.0, 0.0), ActionMask::delta_position(), at(0.4), now + c.latency_s);
      }
      holds += ex.step(at(0.4), now).holding ? 1 : 0;
    }
    EXPECT_EQ(holds, periods) << "latency " << c.latency_s;
  }
}

TEST(Executor, RefusesToStepWithoutASafeStart) {
  Executor ex(config(4), SafetyLimits{});
  EXPECT_THROW((void)ex.step(at(0.4), 0.0), SafetyError);
  ex.reset(at(0.4), 0.0);
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.0);
  (void)ex.step(at(0.4), 0.0);
  // a refused restart must not resume the old chunk
  EXPECT_THROW(ex.reset(at(5.0), 0.1), SafetyError);
  EXPECT_THROW((void)ex.step(at(0.4), 0.1), SafetyError);
  ex.reset(at(0.4), 0.2);
  EXPECT_TRUE(ex.needs_chunk());
  EXPECT_TRUE(ex.step(at(0.4), 0.2).holding);
  // stop(): nothing to step or hold from until the next reset
  ex.stop();
  EXPECT_FALSE(ex.started());
  EXPECT_THROW((void)ex.step(at(0.4), 0.3), SafetyError);
  EXPECT_THROW((void)ex.hold(SafetyEventKind::kHold, "stopped"), SafetyError);
  ex.reset(at(0.4), 0.4);
  EXPECT_THROW((void)ex.step(at(0.4), 0.5, {}, std::numeric_limits<double>::quiet_NaN()),
               SafetyError);  // a measurement time that is not finite
}

TEST(Executor, RefusesAClockThatIsNotFiniteOrRunsBackwards) {
  constexpr double kNan = std::numeric_limits<double>::quiet_NaN();
  Executor ex(config(4), SafetyLimits{});
  EXPECT_THROW(ex.reset(at(0.4), kNan), SafetyError);
  ex.reset(at(0.4), 1.0);
  EXPECT_THROW(ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), kNan), SafetyError);
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 1.1);
  EXPECT_THROW((void)ex.step(at(0.4), kNan), SafetyError);
  (void)ex.step(at(0.4), 1.2);
  // without the check a pending chunk would wait (and the robot hold) until the clock caught up
  try {
    (void)ex.step(at(0.4), 0.5);
    FAIL();
  } catch (const SafetyError& e) {
    EXPECT_EQ(std::string(e.what()),
              "executor: the tick time went back from 1.2 s to 0.5 s; reset() starts a new clock");
  }
  ex.reset(at(0.4), 0.0);  // a new episode may start its clock again
  EXPECT_TRUE(ex.step(at(0.4), 0.0).holding);
  // a restart refused for its clock must not resume the old episode either
  EXPECT_THROW(ex.reset(at(0.4), kNan), SafetyError);
  EXPECT_THROW((void)ex.step(at(0.4), 0.1), SafetyError);
}

TEST(Executor, NonFiniteActionIsHeldAndReported) {
  Executor ex(config(4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ActionChunk chunk = ramp(16, 0.01);
  chunk(1, kY) = std::numeric_limits<double>::quiet_NaN();
  ex.submit(chunk, ActionMask::delta_position(), at(0.4), 0.0);
  const ExecutorStep first = ex.step(at(0.4), 0.0);
  const ExecutorStep second = ex.step(at(0.41), 0.1);
  EXPECT_EQ(second.command, first.command);
  ASSERT_EQ(second.events.size(), 1u);
  EXPECT_EQ(second.events[0].kind, SafetyEventKind::kNonFiniteAction);
  EXPECT_NEAR(ex.step(at(0.41), 0.2).command[kX], 0.43, 1e-12);  // the next finite action
}

TEST(Executor, NonFiniteObservationHoldsAndAsksForAFreshChunk) {
  Executor ex(config(8), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.0);
  const StateVector first = ex.step(at(0.4), 0.0).command;
  RobotState bad = at(0.41);
  bad.pose.position.z() = std::numeric_limits<double>::infinity();
  const ExecutorStep held = ex.step(bad, 0.1);
  EXPECT_TRUE(held.holding);
  EXPECT_EQ(held.command, first);
  EXPECT_EQ(held.events.at(0).kind, SafetyEventKind::kNonFiniteObservation);
  EXPECT_TRUE(ex.needs_chunk());
}

TEST(Executor, RejectsShortChunksAndUnsafeStarts) {
  Executor ex(config(8), SafetyLimits{});
  RobotState nan_state = at(0.4);
  nan_state.gripper = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(ex.reset(nan_state, 0.0), SafetyError);
  ex.reset(at(0.4), 0.0);
  EXPECT_THROW(ex.submit(ramp(15, 0.0), ActionMask::delta_position(), at(0.4), 0.0), DataError);
}

// Property: random chunks with NaN/Inf and wild values, NaN observations and references far
// outside the box never produce an unsafe command.
TEST(Executor, PropertyEveryCommandIsFiniteAndInTheBox) {
  const SafetyLimits limits;
  ExecutorConfig c = config(4);
  c.mode = InferenceMode::kAsync;
  c.latency_s = 0.15;
  Executor ex(c, limits);
  ex.reset(at(0.4), 0.0);
  Rng rng(99);
  RobotState tracked = at(0.4);
  StateVector previous = ex.last_command();
  for (int tick = 0; tick < 20000; ++tick) {
    RobotState observed = tracked;
    const double u = rng.uniform();
    if (u < 0.02) observed.pose.position.y() = std::numeric_limits<double>::quiet_NaN();
    if (u > 0.98) observed.pose.position.x() = 40.0 * rng.normal();  // a wild reference
    if (ex.needs_chunk()) {
      ActionChunk chunk(16, kStateDim);
      for (Eigen::Index i = 0; i < chunk.size(); ++i) {
        const double u = rng.uniform();
        chunk.data()[i] = u < 0.01   ? std::numeric_limits<double>::quiet_NaN()
                          : u < 0.02 ? std::numeric_limits<double>::infinity()
                                     : 3.0 * rng.normal();
      }
      ex.submit(chunk, ActionMask::delta_position(), observed, 0.1 * tick + 0.15);
    }
    const ExecutorStep s = ex.step(observed, 0.1 * tick);
    ASSERT_TRUE(s.command.allFinite());
    ASSERT_TRUE((s.command.head<3>().array() >= limits.workspace_min.array()).all());
    ASSERT_TRUE((s.command.head<3>().array() <= limits.workspace_max.array()).all());
    ASSERT_LE((s.command.head<3>() - previous.head<3>()).norm(),
              ex.safety().max_step_m() * (1 + 1e-12));
    previous = s.command;
    tracked = RobotState::from_vector(s.command);  // a robot that tracks perfectly
  }
}

// a delta-position chunk holding x at `offset` from the reference at every step
ActionChunk constant(int t_p, double offset) { return ramp(t_p, offset, 0.0); }

ExecutorConfig transition_config(Transition transition, int t_p, int t_a) {
  ExecutorConfig c;
  c.t_pred = t_p;
  c.t_exec = t_a;
  c.transition = transition;
  return c;
}

TEST(ExecutorConfig, ValidatesTheTransitionParameters) {
  ExecutorConfig c = transition_config(Transition::kTemporalEnsemble, 4, 1);
  c.ensemble_decay = -0.01;
  EXPECT_THROW(c.validate(), ConfigError);
  c = transition_config(Transition::kAggregate, 4, 1);
  c.queue_threshold = 1.5;
  EXPECT_THROW(c.validate(), ConfigError);
  c.queue_threshold = 0.0;
  EXPECT_NO_THROW(c.validate());
  EXPECT_DOUBLE_EQ(aggregate_old_weight(Aggregate::kWeightedAverage), 0.3);
  EXPECT_DOUBLE_EQ(aggregate_old_weight(Aggregate::kLatestOnly), 0.0);
  EXPECT_DOUBLE_EQ(aggregate_old_weight(Aggregate::kAverage), 0.5);
  EXPECT_DOUBLE_EQ(aggregate_old_weight(Aggregate::kConservative), 0.7);
}

TEST(Executor, TemporalEnsembleWeighsOlderPredictionsMoreAsAct) {
  // chunks holding x = 0.40, 0.41, 0.42, 0.43, 0.44 requested at steps 0..4 (T_p = 4): step k is
  // sum_i exp(-0.01 i) x_i / sum_i exp(-0.01 i) over the chunks covering it, i = 0 the oldest
  Executor ex(transition_config(Transition::kTemporalEnsemble, 4, 1), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  std::vector<double> xs;
  for (int k = 0; k < 5; ++k) {
    ASSERT_TRUE(ex.needs_chunk());
    ex.submit(constant(4, 0.01 * k), ActionMask::delta_position(), at(0.4), 0.1 * k);
    EXPECT_FALSE(ex.needs_chunk());
    xs.push_back(ex.step(at(0.4), 0.1 * k).command[kX]);
  }
  const auto expected = [](int first, int last) {
    double num = 0.0, den = 0.0;
    for (int c = first; c <= last; ++c) {
      const double w = std::exp(-0.01 * (c - first));
      num += w * (0.40 + 0.01 * c);
      den += w;
    }
    return num / den;
  };
  EXPECT_NEAR(xs[0], 0.40, 1e-12);
  EXPECT_NEAR(xs[1], (0.40 + std::exp(-0.01) * 0.41) / (1 + std::exp(-0.01)), 1e-12);
  EXPECT_NEAR(xs[2], expected(0, 2), 1e-12);
  EXPECT_NEAR(xs[3], expected(0, 3), 1e-12);
  EXPECT_NEAR(xs[4], expected(1, 4), 1e-12);  // chunk 0 covered steps 0..3 only
}

TEST(Executor, AggregateMergesTheOverlapAsLeRobot) {
  // T_p = 4, g = 0.5: a new chunk once the queue holds <= 2 actions; LeRobot stamps action j with
  // i0 + j, i0 the last executed step, and merges 0.3 old + 0.7 new where both hold a step
  Executor ex(transition_config(Transition::kAggregate, 4, 1), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ASSERT_TRUE(ex.needs_chunk());
  ex.submit(constant(4, 0.0), ActionMask::delta_position(), at(0.4), 0.0);
  EXPECT_NEAR(ex.step(at(0.4), 0.0).command[kX], 0.40, 1e-12);  // step 0 (i0 = 0 at the start)
  EXPECT_FALSE(ex.needs_chunk());                               // 3 queued
  EXPECT_NEAR(ex.step(at(0.4), 0.1).command[kX], 0.40, 1e-12);
  ASSERT_TRUE(ex.needs_chunk());  // 2 of 4 queued
  // requested at step 2: i0 = 1, so row 0 (step 1) is dropped, rows 1..3 are steps 2, 3, 4
  ex.submit(constant(4, 0.01), ActionMask::delta_position(), at(0.4), 0.2);
  const ExecutorStep merged = ex.step(at(0.4), 0.2);
  EXPECT_EQ(merged.aligned_start, 2);
  EXPECT_NEAR(merged.command[kX], 0.3 * 0.40 + 0.7 * 0.41, 1e-12);
  EXPECT_NEAR(ex.step(at(0.4), 0.3).command[kX], 0.3 * 0.40 + 0.7 * 0.41, 1e-12);
  EXPECT_NEAR(ex.step(at(0.4), 0.4).command[kX], 0.41, 1e-12);  // the new chunk's alone
  EXPECT_TRUE(ex.step(at(0.4), 0.5).holding);
}

TEST(Executor, RtcExecutesTheNewChunkFromTheDelayOnAndRequestsEveryTa) {
  // T_p = 8, T_a = 4, 0.2 s latency at 10 Hz: d = 2
  ExecutorConfig c = transition_config(Transition::kRtc, 8, 4);
  c.latency_s = 0.2;
  Executor ex(c, SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ASSERT_TRUE(ex.needs_chunk());
  EXPECT_EQ(ex.context().planned.rows(), 0);
  EXPECT_EQ(ex.context().delay_steps, 2);
  ex.submit(ramp(8, 0.0), ActionMask::delta_position(), at(0.4), 0.2);  // x = 0.40 + 0.01 h
  EXPECT_TRUE(ex.step(at(0.4), 0.0).holding);
  EXPECT_TRUE(ex.step(at(0.4), 0.1).holding);
  const ExecutorStep first = ex.step(at(0.4), 0.2);  // rows 0, 1 were the delay's
  EXPECT_EQ(first.aligned_start, 3);
  EXPECT_NEAR(first.command[kX], 0.42, 1e-12);
  EXPECT_FALSE(ex.needs_chunk());
  EXPECT_NEAR(ex.step(at(0.4), 0.3).command[kX], 0.43, 1e-12);
  ASSERT_TRUE(ex.needs_chunk());  // 4 steps since the chunk's request
  const ChunkContext context = ex.context();
  ASSERT_EQ(context.planned.rows(), 4);  // rows 4..7 of the chunk, for steps 4..7
  EXPECT_NEAR(context.planned(0, kX), 0.44, 1e-12);
  EXPECT_NEAR(context.planned(3, kX), 0.47, 1e-12);
  ex.submit(ramp(8, 0.05), ActionMask::delta_position(), at(0.4), 0.6);  // x = 0.45 + 0.01 h
  EXPECT_NEAR(ex.step(at(0.4), 0.4).command[kX], 0.44, 1e-12);           // the old plan meanwhile
  EXPECT_NEAR(ex.step(at(0.4), 0.5).command[kX], 0.45, 1e-12);
  const ExecutorStep second = ex.step(at(0.4), 0.6);
  EXPECT_EQ(second.chunk, 1);
  EXPECT_NEAR(second.command[kX], 0.47, 1e-12);
}

TEST(Executor, RollForwardNamesTheStateTheNextChunkStartsFrom) {
  Executor ex(transition_config(Transition::kRollForward, 16, 4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  EXPECT_FALSE(ex.context().execution_state.has_value());  // the first chunk: the measured state
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.0);
  (void)ex.step(at(0.4), 0.0);
  (void)ex.step(at(0.4), 0.1);
  const ChunkContext context = ex.context();
  ASSERT_TRUE(context.execution_state.has_value());
  EXPECT_NEAR((*context.execution_state)[kX], 0.44, 1e-12);  // the chunk's last of T_a = 4
  // the plan in force from the next step: rows 3..16 of the chunk
  ASSERT_EQ(context.planned.rows(), 14);
  EXPECT_NEAR(context.planned(0, kX), 0.43, 1e-12);
}

// a roll-forward chunk that arrives early waits for the last action it was asked from
TEST(Executor, RollForwardStartsAnEarlyChunkAfterThePreviousOnesLastAction) {
  Executor ex(transition_config(Transition::kRollForward, 16, 4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), at(0.4), 0.0);
  std::vector<double> xs;
  xs.push_back(ex.step(at(0.4), 0.0).command[kX]);
  const ChunkContext context = ex.context();  // three actions left: 0.42, 0.43, 0.44
  ASSERT_TRUE(context.execution_state.has_value());
  RobotState from = at(0.4);
  from.pose.position.x() = (*context.execution_state)[kX];
  ex.submit(ramp(16, 0.01), ActionMask::delta_position(), from, 0.05);  // ready after one step
  for (int i = 1; i < 7; ++i) xs.push_back(ex.step(at(xs.back()), 0.1 * i).command[kX]);
  const std::vector<double> expected{0.41, 0.42, 0.43, 0.44, 0.45, 0.46, 0.47};
  for (std::size_t i = 0; i < xs.size(); ++i) EXPECT_NEAR(xs[i], expected[i], 1e-12) << i;
}

TEST(Executor, AHoldDropsThePlan) {
  Executor ex(transition_config(Transition::kRtc, 8, 4), SafetyLimits{});
  ex.reset(at(0.4), 0.0);
  ex.submit(ramp(8, 0.0), ActionMask::delta_position(), at(0.4), 0.0);
  (void)ex.step(at(0.4), 0.0);
  EXPECT_EQ(ex.context().planned.rows(), 7);
  (void)ex.hold(SafetyEventKind::kHold, "test");
  EXPECT_EQ(ex.context().planned.rows(), 0);
  EXPECT_TRUE(ex.needs_chunk());
}

}  // namespace
}  // namespace tandem
