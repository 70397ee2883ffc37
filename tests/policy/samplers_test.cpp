// The torch-free sampler math: schedule, DDIM and flow Euler against closed forms and diffusers.

#include <gtest/gtest.h>

#include <cmath>

#include "oracle.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/ddim_sampler.hpp"
#include "tandem/policy/flow_sampler.hpp"
#include "tandem/policy/noise_schedule.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/steering/rtc.hpp"

namespace tandem {
namespace {

// An identity codec over T_p x 8 values: z-score with mean 0, std 1.
ChunkCodec identity_codec(int horizon, bool clip) {
  Eigen::MatrixXd samples(2, kStateDim);
  samples.row(0).setConstant(-1.0);
  samples.row(1).setConstant(1.0);
  ChunkCodec c;
  c.actions = Normalizer::fit(samples, NormalizationMode::kZScore, "test");
  c.horizon = horizon;
  c.mask = ActionMask{};
  c.clip = clip;
  return c;
}

TEST(NoiseSchedule, SquaredCosineMatchesHandValuesAndDiffusers) {
  const NoiseSchedule s = NoiseSchedule::squared_cosine(100);
  // hand-computed: beta_0 = 1 - abar(0.01) / abar(0), cap 0.999 at the end
  const double abar0 = std::pow(std::cos(0.008 / 1.008 * M_PI / 2), 2);
  const double abar1 = std::pow(std::cos(0.018 / 1.008 * M_PI / 2), 2);
  EXPECT_NEAR(s.betas()[0], 1.0 - abar1 / abar0, 1e-15);
  EXPECT_NEAR(s.betas()[0], 0.0006312815983416931, 1e-15);
  EXPECT_DOUBLE_EQ(s.betas()[99], 0.999);
  EXPECT_NEAR(s.alphas_cumprod()[50], 0.4782646329454781, 1e-13);
  EXPECT_NEAR(s.alphas_cumprod()[99], 2.4285722793500615e-07, 1e-18);
  EXPECT_DOUBLE_EQ(s.alpha_bar(-10), 1.0);
  const auto ref = test::run_oracle(
      {{"op", "diffusion_schedule"}, {"train_steps", 100}, {"inference_steps", 10}});
  for (int i = 0; i < 100; ++i) {
    EXPECT_NEAR(s.betas()[i], ref["betas"][i].get<double>(), 1e-15) << i;
    EXPECT_NEAR(s.alphas_cumprod()[i], ref["alphas_cumprod"][i].get<double>(), 1e-14) << i;
  }
  EXPECT_EQ(ddim_timesteps(100, 10), ref["timesteps"].get<std::vector<int>>());
  EXPECT_EQ(ddim_timesteps(100, 10), (std::vector<int>{90, 80, 70, 60, 50, 40, 30, 20, 10, 0}));
  EXPECT_EQ(ddim_timesteps(100, 3), (std::vector<int>{66, 33, 0}));
  EXPECT_THROW((void)ddim_timesteps(100, 0), ConfigError);
  EXPECT_THROW((void)ddim_timesteps(10, 11), ConfigError);
}

// A perfect epsilon oracle for data concentrated on one chunk x0: eps = (x_t - sqrt(abar) x0) /
// sqrt(1 - abar). Then x^ = x0 at every step and DDIM lands exactly on x0, with or without eta.
TEST(DdimSampler, PerfectEpsilonOracleRecoversTheCleanSample) {
  constexpr int kHorizon = 4;
  const NoiseSchedule schedule = NoiseSchedule::squared_cosine(100);
  Rng data_rng(3);
  Eigen::RowVectorXd x0(kHorizon * kStateDim);
  for (Eigen::Index i = 0; i < x0.size(); ++i) x0[i] = 0.9 * (2 * data_rng.uniform() - 1);
  const Denoiser oracle = [&](const ParticleBatch& x, double t) {
    const double abar = schedule.alpha_bar(static_cast<int>(t));
    ParticleBatch eps = (x.rowwise() - std::sqrt(abar) * x0) / std::sqrt(1 - abar);
    return eps;
  };
  for (const double eta : {0.0, 0.7}) {
    DdimSampler sampler(DdimConfig{100, 10, eta}, oracle, identity_codec(kHorizon, true));
    Rng rng(11);
    ParticleBatch x = sampler.prior(5, rng);
    for (int tau = sampler.steps(); tau >= 1; --tau) {
      const ParticleBatch eps = sampler.predict(x, tau);
      const auto clean = sampler.clean(x, eps, tau);
      ASSERT_EQ(clean.size(), 5U);
      EXPECT_NEAR(clean[2](1, 3), x0[1 * kStateDim + 3], 1e-9) << "tau " << tau;
      sampler.step(x, eps, tau, rng);
    }
    for (Eigen::Index r = 0; r < x.rows(); ++r)
      EXPECT_LT((x.row(r) - x0).cwiseAbs().maxCoeff(), 1e-9);
    const auto chunks = sampler.decode(x);
    EXPECT_NEAR(chunks[0](kHorizon - 1, kGripper), x0[x0.size() - 1], 1e-9);
  }
}

TEST(DdimSampler, OneStepEqualsDiffusersFormulaWithEta) {
  const NoiseSchedule schedule = NoiseSchedule::squared_cosine(100);
  const Denoiser constant = [](const ParticleBatch& x, double) {
    return ParticleBatch::Constant(x.rows(), x.cols(), 0.3);
  };
  DdimSampler sampler(DdimConfig{100, 10, 0.5}, constant, identity_codec(1, false));
  ParticleBatch x = ParticleBatch::Constant(1, kStateDim, 0.8);
  Rng rng(5);
  Rng noise_rng(5);
  const ParticleBatch eps = sampler.predict(x, 5);  // timestep 40 -> 30
  sampler.step(x, eps, 5, rng);
  const double a = schedule.alpha_bar(40), ap = schedule.alpha_bar(30);
  const double x0 = (0.8 - std::sqrt(1 - a) * 0.3) / std::sqrt(a);
  const double sigma = 0.5 * std::sqrt((1 - ap) / (1 - a)) * std::sqrt(1 - a / ap);
  const double z = noise_rng.normal();
  EXPECT_NEAR(x(0, 0), std::sqrt(ap) * x0 + std::sqrt(1 - ap - sigma * sigma) * 0.3 + sigma * z,
              1e-12);
}

// Data a ~ N(0, s^2) per dimension: E[eps - a | x_t] = c(t) x_t with
// c(t) = (t - (1 - t) s^2) / (t^2 + (1 - t)^2 s^2), so Euler gives x_0 = x_1 prod (1 - c(t_k) / S).
TEST(FlowSampler, EulerWithClosedFormVelocityReachesTheAnalyticEndPoint) {
  constexpr double kS2 = 0.25;
  const auto c = [](double t) { return (t - (1 - t) * kS2) / (t * t + (1 - t) * (1 - t) * kS2); };
  const Denoiser velocity = [&](const ParticleBatch& x, double t) {
    return ParticleBatch(c(t) * x);
  };
  FlowSampler sampler(10, velocity, identity_codec(2, false));
  Rng rng(2);
  ParticleBatch x = sampler.prior(3, rng);
  const ParticleBatch x1 = x;
  for (int tau = 10; tau >= 1; --tau) {
    const ParticleBatch v = sampler.predict(x, tau);
    const auto clean = sampler.clean(x, v, tau);
    EXPECT_NEAR(clean[1](0, 0), x(1, 0) - sampler.time(tau) * v(1, 0), 1e-12);
    sampler.step(x, v, tau, rng);
  }
  double factor = 1.0;
  for (int k = 10; k >= 1; --k) factor *= 1.0 - c(k / 10.0) / 10.0;
  EXPECT_LT((x - factor * x1).cwiseAbs().maxCoeff(), 1e-12);
  // a point mass at a: v = (x_t - a) / t, and Euler lands exactly on a
  const double a = 0.37;
  const Denoiser point = [&](const ParticleBatch& xt, double t) {
    return ParticleBatch((xt.array() - a) / t);
  };
  FlowSampler exact(10, point, identity_codec(2, false));
  ParticleBatch y = exact.prior(4, rng);
  for (int tau = 10; tau >= 1; --tau) exact.step(y, exact.predict(y, tau), tau, rng);
  EXPECT_LT((y.array() - a).abs().maxCoeff(), 1e-12);
}

TEST(FlowSampler, WorksUnderFkSteering) {
  // a point-mass flow always returns the same chunk; steering must return it too
  const Denoiser point = [](const ParticleBatch& xt, double t) {
    return ParticleBatch(xt.array() / t);  // data at 0
  };
  FlowSampler sampler(10, point, identity_codec(16, false));
  Basins basins(0.02, {Basin{Eigen::Vector3d::Zero(), 0.05, 100}});
  SteeringConfig config;
  config.pull = false;
  const FkSteering steering(basins, config);
  Rng rng(1);
  const SteeringResult r = steering.sample(sampler, RobotState{}, rng);
  EXPECT_EQ(r.active_basin, 0);
  EXPECT_LT(r.chunk.cwiseAbs().maxCoeff(), 1e-12);
  // at the centre phi = sigmoid(k m) with m = max(R - 4/k, R/2) = 0.025: r = phi^2 (no drift)
  const double phi = 1.0 / (1.0 + std::exp(-100.0 * 0.025));
  EXPECT_NEAR(r.chosen.total(), phi * phi, 1e-12);
}

TEST(Rtc, PrefixWeightsAndGuidanceWeightMatchHandValues) {
  // TRANSITIONS.md's check: start 2, end 6, H 10, linear
  const std::vector<double> linear = prefix_weights(2, 6, 10, PrefixSchedule::kLinear);
  const std::vector<double> expected{1, 1, 0.8, 0.6, 0.4, 0.2, 0, 0, 0, 0};
  for (std::size_t i = 0; i < expected.size(); ++i) EXPECT_NEAR(linear[i], expected[i], 1e-12);
  const std::vector<double> exp = prefix_weights(2, 6, 10, PrefixSchedule::kExp);
  EXPECT_DOUBLE_EQ(exp[1], 1.0);
  EXPECT_NEAR(exp[2], 0.8 * std::expm1(0.8) / (std::exp(1.0) - 1.0), 1e-15);
  EXPECT_DOUBLE_EQ(exp[6], 0.0);
  EXPECT_EQ(prefix_weights(2, 6, 10, PrefixSchedule::kZeros)[2], 0.0);
  EXPECT_EQ(prefix_weights(2, 6, 10, PrefixSchedule::kOnes)[5], 1.0);
  EXPECT_EQ(prefix_weights(8, 3, 10, PrefixSchedule::kExp)[2], 1.0);  // start clamped to end
  EXPECT_THROW((void)prefix_weights(0, 11, 10, PrefixSchedule::kExp), ConfigError);
  // n = 5, beta = 5 at tau = 0, 0.2, ..., 0.8: 5, 4.25, 2.1667, 2.1667, 4.25
  const std::vector<double> w{5, 4.25, 2.0 * (0.16 + 0.36) / (2 * 0.24), 0.52 / 0.24, 4.25};
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(rtc_guidance_weight(0.2 * k, 5.0), w[k], 1e-12);
  EXPECT_NEAR(rtc_guidance_weight(0.4, 5.0), 2.1666666666666665, 1e-12);
}

TEST(Rtc, GuidedFlowMatchesLeRobotsLoopInNumpy) {
  // a linear velocity field v = A x + b t over T_p = 3 chunks; the previous plan holds 2 rows, the
  // delay is 1 step: the whole denoising loop against a numpy port of LeRobot's guided step
  const int horizon = 3, width = horizon * kStateDim;
  Rng init(5);
  Eigen::MatrixXd a(width, width);
  for (Eigen::Index i = 0; i < a.size(); ++i) a.data()[i] = 0.05 * init.normal();
  Eigen::RowVectorXd b(width);
  for (Eigen::Index i = 0; i < width; ++i) b[i] = init.normal();
  const Denoiser field = [&](const ParticleBatch& x, double t) {
    return ParticleBatch((x * a.transpose()).rowwise() + t * b);
  };
  FlowSampler inner(10, field, identity_codec(horizon, false));
  ActionChunk plan(2, kStateDim);
  for (Eigen::Index i = 0; i < plan.size(); ++i) plan.data()[i] = 0.5 * init.normal();
  RtcConfig config;
  config.max_guidance = 10.0;
  RtcSampler rtc(inner, plan, 1, config);
  Rng rng(9);
  ParticleBatch x = rtc.prior(1, rng);
  const ParticleBatch x0 = x;
  for (int tau = rtc.steps(); tau >= 1; --tau) rtc.step(x, rtc.predict(x, tau), tau, rng);
  ActionChunk padded(horizon, kStateDim);
  padded << plan, plan.row(1);
  const nlohmann::json answer =
      test::run_oracle({{"op", "rtc_flow"},
                        {"x", std::vector<double>(x0.data(), x0.data() + width)},
                        {"A", test::to_json_rows(a)},
                        {"b", std::vector<double>(b.data(), b.data() + width)},
                        {"target",
                         [&] {
                           const Eigen::RowVectorXd y = inner.encode(padded);
                           return std::vector<double>(y.data(), y.data() + width);
                         }()},
                        {"horizon", horizon},
                        {"dim", kStateDim},
                        {"steps", 10},
                        {"max_guidance", 10.0},
                        {"start", 1},
                        {"end", 2},
                        {"schedule", "exp"}});
  const std::vector<double> expected = answer["x"];
  for (int i = 0; i < width; ++i) EXPECT_NEAR(x(0, i), expected[i], 1e-9) << "value " << i;
  // the unguided loop ends elsewhere: the guidance did something
  ParticleBatch plain = x0;
  for (int tau = 10; tau >= 1; --tau) inner.step(plain, inner.predict(plain, tau), tau, rng);
  EXPECT_GT((plain - x).norm(), 1e-3);
}

TEST(Rtc, ShiftCleanMovesThePredictedCleanSampleOfBothSamplers) {
  const Denoiser field = [](const ParticleBatch& x, double t) {
    return ParticleBatch(0.3 * x.array() + t);
  };
  const ChunkCodec codec = identity_codec(2, false);
  FlowSampler flow(10, field, codec);
  DdimSampler ddim(DdimConfig{}, field, codec);
  Rng rng(3);
  const ParticleBatch x = gaussian_particles(2, 2 * kStateDim, rng);
  const ParticleBatch shift = gaussian_particles(2, 2 * kStateDim, rng);
  for (Sampler* s : std::vector<Sampler*>{&flow, &ddim}) {
    for (int tau : {10, 4, 1}) {
      const ParticleBatch p = s->predict(x, tau);
      const ParticleBatch moved = s->clean_normalized(x, s->shift_clean(p, shift, tau), tau);
      EXPECT_LT((moved - s->clean_normalized(x, p, tau) - shift).cwiseAbs().maxCoeff(), 1e-9);
    }
  }
}

TEST(Rtc, StrongGuidanceFreezesThePrefixAndAnEmptyPlanChangesNothing) {
  // a point-mass flow whose data is 0 (x^ = 0 at every step), a hard mask on the first d = 2
  // rows: the last Euler step leaves x = w(tau = 0.9) Y / S there, w = 0.82 / 0.09, and 0 elsewhere
  const Denoiser point = [](const ParticleBatch& x, double t) {
    return ParticleBatch(x.array() / t);
  };
  const ChunkCodec codec = identity_codec(4, false);
  FlowSampler inner(10, point, codec);
  ActionChunk plan = ActionChunk::Constant(3, kStateDim, 0.5);
  RtcConfig config;
  config.max_guidance = 10.0;
  config.schedule = PrefixSchedule::kZeros;
  RtcSampler rtc(inner, plan, 2, config);
  Rng rng(4);
  const ActionChunk guided = sample_base(rtc, rng);
  EXPECT_LT((guided.topRows(2).array() - 0.5 * (0.82 / 0.09) / 10.0).abs().maxCoeff(), 1e-9);
  EXPECT_LT(guided.bottomRows(2).cwiseAbs().maxCoeff(), 1e-9);  // W = 0 there
  RtcSampler none(inner, ActionChunk(0, kStateDim), 2, config);
  Rng a(7), b(7);
  EXPECT_LT((sample_base(none, a) - sample_base(inner, b)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_THROW(RtcSampler(inner, ActionChunk::Zero(5, kStateDim), 0, config), ConfigError);
}

TEST(ChunkCodec, PerStepAndSharedStatisticsRoundTrip) {
  Rng rng(8);
  Eigen::MatrixXd chunks(40, 3 * kStateDim);
  for (Eigen::Index i = 0; i < chunks.size(); ++i) chunks.data()[i] = rng.normal() * (1 + i % 3);
  for (const bool per_step : {true, false}) {
    ChunkCodec codec;
    codec.horizon = 3;
    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> flat = chunks;
    codec.actions =
        per_step
            ? Normalizer::fit(chunks, NormalizationMode::kQuantile, "t")
            : Normalizer::fit(
                  Eigen::Map<
                      const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
                      flat.data(), 120, kStateDim),
                  NormalizationMode::kQuantile, "t");
    EXPECT_EQ(codec.per_step(), per_step);
    const Eigen::MatrixXd z = codec.normalize_rows(chunks);
    // step 2, dimension 5 of chunk 7: per-step statistics use that column only
    const int column = 2 * kStateDim + 5;
    const Normalizer& n = codec.actions;
    const int d = per_step ? column : 5;
    EXPECT_NEAR(z(7, column),
                (chunks(7, column) - n.q01()[d]) / (n.q99()[d] - n.q01()[d] + 1e-6) * 2 - 1, 1e-12);
    const ActionChunk back = codec.decode(z.row(7));
    EXPECT_NEAR(back(2, 5), chunks(7, column), 1e-12);
    EXPECT_LT((codec.encode(back) - z.row(7)).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_EQ(codec.mean_chunk().rows(), 3);
  }
  ChunkCodec wrong;
  wrong.horizon = 3;
  wrong.actions = Normalizer::fit(Eigen::MatrixXd::Ones(2, 5), NormalizationMode::kZScore, "t");
  EXPECT_THROW((void)wrong.per_step(), DataError);
}

TEST(Normalizer, MatchesNumpyAndRoundTrips) {
  Rng rng(4);
  Eigen::MatrixXd x(57, 3);
  for (Eigen::Index r = 0; r < x.rows(); ++r) {
    x(r, 0) = rng.normal() * 0.2 + 1.0;
    x(r, 1) = rng.uniform() * 5;
    x(r, 2) = 0.5;  // constant
  }
  const auto ref = test::run_oracle({{"op", "normalizer"}, {"samples", test::to_json_rows(x)}});
  for (const auto mode : {NormalizationMode::kZScore, NormalizationMode::kQuantile}) {
    const Normalizer n = Normalizer::fit(x, mode, "test");
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(n.mean()[c], ref["mean"][c].get<double>(), 1e-12);
      EXPECT_NEAR(n.std()[c], ref["std"][c].get<double>(), 1e-12);
      EXPECT_NEAR(n.q01()[c], ref["q01"][c].get<double>(), 1e-12);
      EXPECT_NEAR(n.q99()[c], ref["q99"][c].get<double>(), 1e-12);
    }
    const Eigen::MatrixXd z = n.normalize(x);
    EXPECT_LT((n.unnormalize(z) - x).cwiseAbs().maxCoeff(), 1e-12);
    if (mode == NormalizationMode::kQuantile) {
      const double q01 = ref["q01"][1].get<double>(), q99 = ref["q99"][1].get<double>();
      EXPECT_NEAR(z(4, 1), (x(4, 1) - q01) / (q99 - q01 + 1e-6) * 2 - 1, 1e-12);
    } else {
      EXPECT_NEAR(z(4, 0), (x(4, 0) - ref["mean"][0].get<double>()) / ref["std"][0].get<double>(),
                  1e-12);
      EXPECT_DOUBLE_EQ(z(4, 2), 0.0);  // a constant dimension is centred, not blown up
    }
    const Normalizer back = Normalizer::from_json(n.to_json(), 3, "test");
    EXPECT_LT((back.normalize(x) - z).cwiseAbs().maxCoeff(), 1e-15);
    EXPECT_THROW((void)Normalizer::from_json(n.to_json(), 4, "stats.json"), DataError);
  }
  Eigen::MatrixXd bad = x;
  bad(3, 1) = std::nan("");
  EXPECT_THROW((void)Normalizer::fit(bad, NormalizationMode::kZScore, "test"), DataError);
}

}  // namespace
}  // namespace tandem
