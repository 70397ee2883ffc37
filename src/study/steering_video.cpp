#include "tandem/study/steering_video.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <memory>
#include <optional>

#include "tandem/core/atomic_file.hpp"
#include "tandem/core/error.hpp"
#include "tandem/sim/video.hpp"
#include "tandem/study/report_page.hpp"
#include "tandem/study/study_trials.hpp"

namespace tandem {

void SteeringVideoConfig::validate() const {
  const char* study = "steering-video";
  if (basins.empty()) throw ConfigError("steering-video: give --basins basins.json");
  require_at_least(study, "t-exec", t_exec, 1);
  require_at_least(study, "particles", particles, 2);
  require_at_least(study, "speed", speed, 0.1);
  require_at_least(study, "duration", duration_s, 1.0);
  require_at_least(study, "fps", fps, 1);
  if (fps > 60) throw ConfigError(fmt::format("steering-video: --fps must be <= 60, got {}", fps));
  if (width < 64 || height < 48 || width % 2 != 0 || height % 2 != 0 ||
      width > sim::kMaxViewWidth || height > sim::kMaxViewHeight) {
    throw ConfigError(fmt::format(
        "steering-video: --size must be even, from 64 x 48 to {} x {} per half, got {} x {}",
        sim::kMaxViewWidth, sim::kMaxViewHeight, width, height));
  }
}

namespace {

Eigen::MatrixX3d positions(const ActionChunk& chunk, const ActionMask& mask,
                           const RobotState& reference) {
  Eigen::MatrixX3d p(chunk.rows(), 3);
  for (Eigen::Index h = 0; h < chunk.rows(); ++h)
    p.row(h) = absolute_position(chunk, static_cast<int>(h), mask, reference).transpose();
  return p;
}

void add_path(std::vector<sim::Marker>& out, const Eigen::MatrixX3d& path, double radius,
              const std::array<float, 4>& rgba) {
  for (Eigen::Index h = 0; h + 1 < path.rows(); ++h) {
    sim::Marker m;
    m.shape = sim::Marker::Shape::kSegment;
    m.from = path.row(h).transpose();
    m.to = path.row(h + 1).transpose();
    m.radius = radius;
    m.rgba = rgba;
    out.push_back(m);
  }
}

}  // namespace

std::vector<sim::Marker> steering_markers(const ShownChunks& shown, const Basins& basins,
                                          const Eigen::Vector3d& tcp) {
  std::vector<sim::Marker> out;
  const Basin& basin = basins.at(basins.nearest(tcp));
  sim::Marker sphere;
  sphere.from = basin.center;
  sphere.radius = basin.radius;
  sphere.rgba = {0.15F, 0.85F, 0.35F, 0.22F};
  out.push_back(sphere);
  for (const Eigen::MatrixX3d& path : shown.candidates)
    add_path(out, path, 0.003, {0.1F, 0.4F, 1.0F, 0.7F});
  if (shown.commanded.rows() > 0) {
    add_path(out, shown.commanded, 0.005, {1.0F, 0.45F, 0.0F, 1.0F});
    sim::Marker end;
    end.from = shown.commanded.bottomRows<1>().transpose();
    end.radius = 0.009;
    end.rgba = {1.0F, 0.45F, 0.0F, 1.0F};
    out.push_back(end);
  }
  return out;
}

ShowingPolicy::ShowingPolicy(ChunkPolicy& policy, int samples, std::uint64_t seed)
    : policy_(policy), samples_(samples), rng_(seed) {}

ChunkDecision ShowingPolicy::decide(const std::deque<ObservationFrame>& history,
                                    const ChunkContext& context, Rng& rng) {
  ChunkDecision d = policy_.decide(history, context, rng);
  const RobotState reference = d.reference.value_or(history.back().robot);
  ShownChunks shown;
  shown.commanded = positions(d.chunk, mask(), reference);
  if (!d.particles.empty()) {
    for (const ActionChunk& c : d.particles)
      shown.candidates.push_back(positions(c, mask(), reference));
  } else {
    shown.candidates.push_back(shown.commanded);
    for (int k = 1; k < samples_; ++k) {
      const ChunkDecision extra = policy_.decide(history, context, rng_);
      shown.candidates.push_back(positions(extra.chunk, mask(), reference));
    }
  }
  latest_ = std::move(shown);
  return d;
}

namespace {

// the frames of one trial: one per 1 / fps s of simulated time, captioned with the time and the
// drift so far
struct Filmed {
  SteeringVideoTrial trial;
  std::vector<Image> frames;
};

Filmed film(const SteeringVideoConfig& c, const StudyCondition& condition, const Basins& basins,
            const std::string& label) {
  TrialSpec t = task_trial(c.policy, "mini-chair", trial_person(c.profile, c.population, 0, c.seed),
                           c.duration_s, c.t_exec, condition, c.particles, c.seed);
  t.idle = true;
  Filmed out;
  out.trial.condition = condition.name;
  ShowingPolicy* showing = nullptr;
  std::optional<sim::Renderer> renderer;
  std::optional<Eigen::Vector3d> aim;
  TrialDisplay display;
  display.wrap = [&](ChunkPolicy& policy) {
    auto wrapper = std::make_unique<ShowingPolicy>(policy, c.particles, c.seed + 1000);
    showing = wrapper.get();
    return std::unique_ptr<ChunkPolicy>(std::move(wrapper));
  };
  display.on_step = [&](const sim::Env& env) {
    const sim::Observation now = env.observe();
    // frame k shows the instant (k + 1) / fps: duration x fps frames
    if (now.time * c.fps + 1e-9 < static_cast<double>(out.frames.size() + 1)) return;
    if (!renderer) renderer.emplace(env.scene());
    sim::View view;
    view.width = c.width;
    view.height = c.height;
    // close on the basin the trial starts in, from the person's side of the table
    if (!aim) aim = basins.at(basins.nearest(now.robot.pose.position)).center;
    view.free = sim::FreeCamera{*aim, 0.5, 150.0, -40.0};
    view.markers = steering_markers(showing->latest(), basins, now.robot.pose.position);
    view.caption =
        fmt::format("{}  t {:.1f} s  drift {:.2f} m", label, now.time, env.stats().path_length);
    out.frames.push_back(renderer->render(env, view));
  };
  TrialRunOptions options;
  options.basins = c.basins;
  const RolloutEpisode e = run_displayed_trial(t, options, display);
  out.trial.drift_m = e.stats.path_length;
  out.trial.false_commitments = e.stats.false_commitments;
  out.trial.chunks = e.chunks;
  out.trial.frames = static_cast<int>(out.frames.size());
  return out;
}

Image side_by_side(const Image& left, const Image& right) {
  Image both;
  both.width = left.width + right.width;
  both.height = left.height;
  both.pixels.resize(static_cast<std::size_t>(both.width) * both.height * 3);
  for (int y = 0; y < both.height; ++y) {
    auto row = both.pixels.begin() + static_cast<std::ptrdiff_t>(y) * both.width * 3;
    row = std::copy_n(left.pixels.begin() + static_cast<std::ptrdiff_t>(y) * left.width * 3,
                      left.width * 3, row);
    std::copy_n(right.pixels.begin() + static_cast<std::ptrdiff_t>(y) * right.width * 3,
                right.width * 3, row);
  }
  return both;
}

}  // namespace

std::vector<SteeringVideoTrial> write_steering_video(
    const SteeringVideoConfig& c, const std::filesystem::path& out,
    const std::function<void(int, int)>& progress) {
  c.validate();
  const Basins basins = Basins::load(c.basins);
  const std::string steered_label = fmt::format("FK steering M={} + pull", c.particles);
  const Filmed plain = film(c, {"speed", c.speed, false, false}, basins, "unsteered");
  if (progress) progress(1, 2);
  const Filmed steered = film(c, {"speed+steer+pull", c.speed, true, true}, basins, steered_label);
  if (progress) progress(2, 2);

  sim::WebmWriter video(out / "steering.webm", 2 * c.width, c.height, c.fps);
  const std::size_t n = std::max(plain.frames.size(), steered.frames.size());
  Image poster;
  for (std::size_t i = 0; i < n; ++i) {
    // a trial that ended early (an experimenter reset never ends one; the time limit does)
    // holds its last frame
    const Image frame = side_by_side(plain.frames[std::min(i, plain.frames.size() - 1)],
                                     steered.frames[std::min(i, steered.frames.size() - 1)]);
    if (i == n / 2) poster = frame;
    video.add(frame);
  }
  video.finish();
  sim::write_png(out / "poster.png", poster);

  ReportPage page;
  page.title = "Steering made visible";
  page.intro = fmt::format(
      "Two idle trials of the same policy, person and seed (privileged state, T_a {}, speed "
      "{}, {} s each): the robot holds the screwdriver at the pre-hand-over boundary and the "
      "person never asks. Left: the base policy; right: FK steering over M = {} particles and "
      "the basin pull. Thin blue paths: the end-effector positions of the chunks the last query "
      "chose among (the left shows {} base samples of the same observation, drawn for display "
      "only; the right the final particles); thick orange path: the commanded chunk; green "
      "sphere: the active basin (centre B_j, radius R_j).",
      c.t_exec, c.speed, c.duration_s, c.particles, c.particles);
  page.videos.push_back({"steering-video", "steering.webm", "poster.png",
                         "unsteered (left) and steered + pulled (right), in simulated time"});
  std::string csv = "condition,seed,drift_m,false_commitments,chunks,frames\n";
  for (const Filmed* f : {&plain, &steered}) {
    csv += fmt::format("{},{},{:.17g},{},{},{}\n", f->trial.condition, c.seed, f->trial.drift_m,
                       f->trial.false_commitments, f->trial.chunks, f->trial.frames);
  }
  write_file_atomic(out / "trials.csv", csv);
  page.csv_files = {"trials.csv"};
  ReportTable table{"The two trials",
                    {"trial", "waiting drift (m)", "false commitments", "policy queries", "frames"},
                    {}};
  for (const Filmed* f : {&plain, &steered}) {
    table.rows.push_back({f->trial.condition, fmt::format("{:.3f}", f->trial.drift_m),
                          std::to_string(f->trial.false_commitments),
                          std::to_string(f->trial.chunks), std::to_string(f->trial.frames)});
  }
  page.tables.push_back(std::move(table));
  write_report_page(out, page);
  return {plain.trial, steered.trial};
}

}  // namespace tandem
