// The core demo: basins from generated waiting data, then the same leaky waiting policy sampled
// with and without steering, as a Markdown report.

#include <fmt/format.h>

#include <filesystem>
#include <string>
#include <vector>

#include "commands.hpp"
#include "tandem/core/atomic_file.hpp"
#include "tandem/core/csv.hpp"
#include "tandem/core/min_jerk.hpp"
#include "tandem/core/random.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/steering/mixture_flow_sampler.hpp"
#include "tandem/steering/waiting_frames.hpp"

namespace tandem::cli {

namespace {

struct DemoOptions {
  std::string out = "reports/demo";
  std::uint64_t seed = 0;
  int calls = 1000;
  int episodes = 20;
};

// Demonstrations at 20 Hz in which the teleoperator waits at a home pose and at a pre-hand-over
// pose, a little off the nominal spot each episode, and moves between them.
struct WaitingData {
  PointSet waiting;  // positions of the frames waiting_frames() selected
  int frames = 0;
};

WaitingData generate_waiting_data(int episodes, Rng& rng) {
  const std::vector<Eigen::Vector3d> poses = {{0.45, 0.20, 0.25}, {0.30, -0.15, 0.35}};
  constexpr double kRate = 20.0;
  WaitingData data;
  std::vector<Eigen::Vector3d> selected;
  for (int e = 0; e < episodes; ++e) {
    std::vector<Eigen::Vector3d> positions;
    Eigen::Vector3d x = poses[1];
    for (const Eigen::Vector3d& nominal : {poses[1], poses[0], poses[1]}) {
      Eigen::Vector3d spot = nominal;
      for (int d = 0; d < 3; ++d) spot[d] += 0.01 * rng.normal();
      // a minimum-jerk move to the spot, then 2-5 s of waiting with sub-millimetre tremor
      const MinJerkSegment move{x, spot, 0.0, 1.5};
      for (int i = 1; i <= 30; ++i) positions.push_back(move.at(i / kRate));
      const int wait_frames = static_cast<int>((2.0 + 3.0 * rng.uniform()) * kRate);
      x = spot;
      for (int i = 0; i < wait_frames; ++i) {
        for (int d = 0; d < 3; ++d) x[d] = spot[d] + 0.00005 * rng.normal();
        positions.push_back(x);
      }
    }
    Eigen::VectorXd t(static_cast<Eigen::Index>(positions.size()));
    Eigen::MatrixXd p(t.size(), 3);
    for (Eigen::Index i = 0; i < t.size(); ++i) {
      t[i] = static_cast<double>(i) / kRate;
      p.row(i) = positions[static_cast<std::size_t>(i)].transpose();
    }
    for (int i : waiting_frames(t, p, WaitingConfig{})) selected.push_back(p.row(i).transpose());
    data.frames += static_cast<int>(t.size());
  }
  data.waiting.resize(static_cast<Eigen::Index>(selected.size()), 3);
  for (std::size_t i = 0; i < selected.size(); ++i) {
    data.waiting.row(static_cast<Eigen::Index>(i)) = selected[i].transpose();
  }
  return data;
}

// A histogram of the chosen chunks' end distances, one bar colour per condition, as SVG.
std::string end_distance_svg(const std::vector<std::string>& names,
                             const std::vector<std::vector<double>>& distances) {
  constexpr int kBins = 20;
  constexpr double kMax = 0.20;  // m
  constexpr int kWidth = 640;
  constexpr int kHeight = 300;
  constexpr int kLeft = 50;
  constexpr int kBottom = 40;
  const char* colours[] = {"#d9534f", "#337ab7", "#5cb85c", "#f0ad4e"};
  std::vector<std::vector<int>> counts(distances.size(), std::vector<int>(kBins, 0));
  int top = 1;
  for (std::size_t c = 0; c < distances.size(); ++c) {
    for (double d : distances[c]) {
      const int bin = std::min(kBins - 1, static_cast<int>(d / kMax * kBins));
      top = std::max(top, ++counts[c][static_cast<std::size_t>(bin)]);
    }
  }
  const double plot_w = kWidth - kLeft - 10;
  const double plot_h = kHeight - kBottom - 30;
  const double bar_w = plot_w / kBins / static_cast<double>(distances.size());
  std::string svg = fmt::format(
      R"svg(<svg xmlns="http://www.w3.org/2000/svg" width="{0}" height="{1}" font-family="sans-serif" font-size="11">
<rect width="{0}" height="{1}" fill="white"/>
<line x1="{2}" y1="{3}" x2="{4}" y2="{3}" stroke="black"/>
<line x1="{2}" y1="30" x2="{2}" y2="{3}" stroke="black"/>
<text x="{5}" y="{6}" text-anchor="middle">end of the chosen chunk: distance to the basin centre (m)</text>
<text x="12" y="{7}" transform="rotate(-90 12 {7})" text-anchor="middle">chunks</text>
<text x="{2}" y="{8}" text-anchor="middle">0</text><text x="{4}" y="{8}" text-anchor="middle">{9:.2f}</text>
<text x="{10}" y="34" text-anchor="end">{11}</text>
)svg",
      kWidth, kHeight, kLeft, kHeight - kBottom, kLeft + plot_w, kLeft + plot_w / 2, kHeight - 8,
      30 + plot_h / 2, kHeight - kBottom + 14, kMax, kLeft - 4, top);
  for (std::size_t c = 0; c < distances.size(); ++c) {
    for (int b = 0; b < kBins; ++b) {
      const double h = plot_h * counts[c][static_cast<std::size_t>(b)] / top;
      const double x = kLeft + (b + static_cast<double>(c) / distances.size()) * plot_w / kBins;
      svg += fmt::format(R"(<rect x="{:.1f}" y="{:.1f}" width="{:.1f}" height="{:.1f}" fill="{}"/>)"
                         "\n",
                         x, kHeight - kBottom - h, bar_w, h, colours[c % 4]);
    }
    svg += fmt::format(
        R"(<rect x="{}" y="{}" width="10" height="10" fill="{}"/><text x="{}" y="{}">{}</text>)"
        "\n",
        kWidth - 230, 12 + 14 * c, colours[c % 4], kWidth - 215, 21 + 14 * c, names[c]);
  }
  return svg + "</svg>\n";
}

struct ConditionSummary {
  std::string name;
  int moves = 0;
  double end_distance = 0.0;
  double pull_weight = 0.0;
};

void run_demo(const DemoOptions& o) {
  const std::filesystem::path out(o.out);
  Rng rng(o.seed);
  const WaitingData data = generate_waiting_data(o.episodes, rng);
  std::string points_csv = "x,y,z\n";
  for (Eigen::Index i = 0; i < data.waiting.rows(); ++i) {
    points_csv += csv_row({data.waiting(i, 0), data.waiting(i, 1), data.waiting(i, 2)}) + "\n";
  }
  write_file_atomic(out / "waiting_points.csv", points_csv);
  const Basins basins = Basins::fit(data.waiting, BasinConfig{});
  basins.save(out / "basins.json");
  fmt::print("demo: {} of {} generated frames are waiting frames; {} basins\n", data.waiting.rows(),
             data.frames, basins.size());

  // the policy waits at the pre-hand-over basin, but 20 % of its chunks leak the hand-over motion
  MixtureFlowSampler policy = MixtureFlowSampler::stay_or_move(0.8, {0.0, 0.15, 0.05}, 0.003);
  const Basin& handover = basins.at(basins.nearest({0.45, 0.20, 0.25}));
  RobotState inside;
  inside.pose.position = handover.center;
  RobotState outside;
  outside.pose.position = handover.center + Eigen::Vector3d(0.0, 0.0, 2.0 * handover.radius + 0.02);

  SteeringConfig unsteered;
  unsteered.steer = false;
  unsteered.pull = false;
  const FkSteering base(basins, unsteered);
  const FkSteering steered(basins, SteeringConfig{});
  struct Condition {
    const char* name;
    const FkSteering* steering;
    const RobotState* state;
  };
  const std::vector<Condition> conditions = {{"unsteered, in basin", &base, &inside},
                                             {"steer + pull, in basin", &steered, &inside},
                                             {"unsteered, outside basin", &base, &outside},
                                             {"steer + pull, outside basin", &steered, &outside}};
  std::string choices = "condition,call,component,end_distance_m,reward,pull_weight\n";
  std::vector<ConditionSummary> summaries;
  std::vector<std::vector<double>> distances(conditions.size());
  for (std::size_t c = 0; c < conditions.size(); ++c) {
    ConditionSummary summary{conditions[c].name};
    for (int call = 0; call < o.calls; ++call) {
      Rng call_rng(o.seed * 1000003ULL + static_cast<std::uint64_t>(call));
      const SteeringResult r =
          conditions[c].steering->sample(policy, *conditions[c].state, call_rng);
      const ActionChunk chosen = r.chunk;
      const int component = policy.nearest_component(chosen);
      const Eigen::Vector3d end = absolute_position(chosen, static_cast<int>(chosen.rows()) - 1,
                                                    policy.mask(), *conditions[c].state);
      const double distance = (end - handover.center).norm();
      summary.moves += component == 1 ? 1 : 0;
      summary.end_distance += distance / o.calls;
      if (conditions[c].state == &inside) distances[c].push_back(distance);
      summary.pull_weight += r.pull_weight / o.calls;
      choices +=
          fmt::format("{},{},{},{:.6f},{:.6f},{:.6f}\n", c, call, component == 1 ? "move" : "stay",
                      distance, r.chosen.total(), r.pull_weight);
    }
    summaries.push_back(summary);
  }
  write_file_atomic(out / "choices.csv", choices);
  write_file_atomic(
      out / "end_distance.svg",
      end_distance_svg({conditions[0].name, conditions[1].name}, {distances[0], distances[1]}));

  std::string table =
      "| condition | calls | move chunks chosen | share | mean end distance to B_j (m) | mean "
      "w_pull |\n|---|---|---|---|---|---|\n";
  for (const ConditionSummary& s : summaries) {
    table += fmt::format("| {} | {} | {} | {:.1f} % | {:.4f} | {:.3f} |\n", s.name, o.calls,
                         s.moves, 100.0 * s.moves / o.calls, s.end_distance, s.pull_weight);
  }
  std::string report = fmt::format(
      "# tandem core demo\n\n"
      "Basins were fitted (MeanShift, sklearn semantics) to the waiting frames of {} generated "
      "demonstrations; see `basins.json`. The policy is an exact flow-matching sampler whose "
      "chunks stay put 80 % of the time and leak a hand-over motion 20 % of the time. Each "
      "condition draws {} chunks (seeded); steering uses the paper's defaults (M = 16, lambda = 2, "
      "k = 100, p = 0.05, s = 2). Outside the basin steering must change nothing.\n\n"
      "Basin of the hand-over pose: centre [{:.4f}, {:.4f}, {:.4f}], radius {:.4f} m, support {}."
      "\n\n{}\n![End distance of the chosen chunks, robot in the basin](end_distance.svg)\n\n"
      "Per-call choices: `choices.csv`.\n",
      o.episodes, o.calls, handover.center.x(), handover.center.y(), handover.center.z(),
      handover.radius, handover.support, table);
  write_file_atomic(out / "report.md", report);
  fmt::print("\n{}\nreport: {}\n", table, (out / "report.md").string());
}

}  // namespace

void add_demo_command(CLI::App& app) {
  auto options = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "demo", "Core demo: basins from generated waiting data, steered vs unsteered choices");
  cmd->add_option("--out", options->out, "report folder")->capture_default_str();
  cmd->add_option("--seed", options->seed, "random seed")->capture_default_str();
  cmd->add_option("--calls", options->calls, "sampling calls per condition")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--episodes", options->episodes, "generated demonstrations")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->callback([options] { run_demo(*options); });
}

}  // namespace tandem::cli
