// tandem serve on loopback: round-trip overhead (client wall time minus the policy's own
// inference) for an 8-D state plus two 224 x 224 x 3 images, from tandem's C++ RemotePolicy and
// from an openpi-style Python client, and requests/s with 4 Python clients at once.
//
//   build/default/bench/tandem_serve_bench [requests]

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "tandem/policy/threads.hpp"
#include "tandem/policy/trainer.hpp"
#include "tandem/serve/policy_server.hpp"
#include "tandem/serve/remote_policy.hpp"

namespace tandem {
namespace {

constexpr int kSide = 224;

// windows of an 8-D robot state and two camera images, enough to build a policy of that shape
WindowSet camera_windows(int count) {
  WindowSet w;
  w.state_dim = kStateDim;
  w.state_widths = {3, 4, 1};
  Rng rng(1);
  w.states.resize(count, kStateDim);
  w.actions.resize(count, 16 * kStateDim);
  w.reference.resize(count, kStateDim);
  for (int i = 0; i < count; ++i) {
    w.states.row(i) << 0.3F, 0.0F, 0.4F, 0, 0, 0, 1, 1;
    w.reference.row(i) = w.states.row(i);
  }
  for (Eigen::Index i = 0; i < w.actions.size(); ++i)
    w.actions.data()[i] = static_cast<float>(0.01 * rng.normal());
  w.demo.assign(static_cast<std::size_t>(count), 0);
  for (const char* key : {"front_image", "wrist_image"}) {
    ImageSeries& s = w.images[key];
    s.height = s.width = kSide;
    s.pixels.resize(static_cast<std::size_t>(count) * kSide * kSide * 3);
    for (std::size_t p = 0; p < s.pixels.size(); ++p)
      s.pixels[p] = static_cast<std::uint8_t>(p * 31);
  }
  for (int i = 0; i < count; ++i) w.image_frames.push_back(i);
  return w;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? -1.0 : v[v.size() / 2];
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? -1.0 : v[static_cast<std::size_t>(q * (v.size() - 1))];
}

int run(int requests) {
  set_compute_threads(1);
  RunConfig c = run_config_from_json(
      read_config_file(std::filesystem::path(TANDEM_SOURCE_DIR) / "configs" / "dit-small.yaml"));
  c.policy.window.obs_horizon = 1;
  c.policy.window.state_keys = {"eef_pos", "eef_quat", "gripper"};
  c.policy.window.image_keys = {"front_image", "wrist_image"};
  c.policy.serve_keys = {{"observation/state", "state"},
                         {"observation/image", "front_image"},
                         {"observation/wrist_image", "wrist_image"},
                         {"prompt", "prompt"}};
  c.train.steps = 1;
  c.train.batch_size = 4;
  Trainer trainer(c, camera_windows(8), {}, {});
  auto served = std::make_shared<const serve::ServedPolicy>(trainer.policy(), std::nullopt,
                                                            serve::ServeOptions{});
  serve::ServerConfig config;
  config.port = 0;
  serve::PolicyServer server(served, config);
  std::thread thread([&server] { server.run(); });
  const std::string url = fmt::format("ws://127.0.0.1:{}", server.port());

  // tandem's own client
  serve::RemotePolicy remote(url);
  ObservationFrame frame;
  frame.features["eef_pos"] = Eigen::Vector3f(0.3F, 0.0F, 0.4F);
  frame.features["eef_quat"] = Eigen::Vector4f(0, 0, 0, 1);
  frame.features["gripper"] = Eigen::VectorXf::Constant(1, 1.0F);
  for (const char* key : {"front_image", "wrist_image"}) {
    Image image{kSide, kSide, std::vector<std::uint8_t>(kSide * kSide * 3, 128)};
    frame.images[key] = image;
  }
  const std::deque<ObservationFrame> history{frame};
  Rng rng(0);
  std::vector<double> totals, overheads;
  for (int i = 0; i < requests + 10; ++i) {
    const auto start = std::chrono::steady_clock::now();
    (void)remote.decide(history, rng);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (i < 10) continue;  // warm-up
    totals.push_back(ms);
    overheads.push_back(ms - remote.last_infer_ms());
  }

  // an openpi-style Python client: the same observation, msgpack-numpy, websocket-client
  const std::string dir = std::filesystem::temp_directory_path() / "tandem-serve-bench.json";
  const std::string command =
      fmt::format("{} {}/bench/serve_roundtrip.py {} {} > {}", TANDEM_PYTHON, TANDEM_SOURCE_DIR,
                  server.port(), requests, dir);
  const int rc = std::system(command.c_str());
  server.stop();
  thread.join();
  if (rc != 0) {
    fmt::print(stderr, "serve_roundtrip.py failed ({})\n", rc);
    return 1;
  }
  std::ifstream in(dir);
  const nlohmann::json py = nlohmann::json::parse(in);
  fmt::print(
      "| client | requests | total median (ms) | policy inference median (ms) | overhead median "
      "(ms) | overhead p90 (ms) |\n");
  fmt::print("|---|---|---|---|---|---|\n");
  std::vector<double> inference;
  for (std::size_t i = 0; i < totals.size(); ++i) inference.push_back(totals[i] - overheads[i]);
  fmt::print("| tandem RemotePolicy (C++) | {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} |\n", requests,
             median(totals), median(inference), median(overheads), percentile(overheads, 0.9));
  fmt::print("| openpi-style Python client | {} | {:.3f} | {:.3f} | {:.3f} | {:.3f} |\n", requests,
             py["total_median_ms"].get<double>(), py["infer_median_ms"].get<double>(),
             py["overhead_median_ms"].get<double>(), py["overhead_p90_ms"].get<double>());
  fmt::print(
      "\nPython client's overhead: {:.3f} ms on the server outside the policy (decode, checks, "
      "filter, encode), {:.3f} ms outside the server (client packing, websocket, loopback)\n",
      py["server_side_median_ms"].get<double>(), py["outside_server_median_ms"].get<double>());
  fmt::print("\n4 Python clients at once: {:.1f} requests/s ({} each)\n",
             py["requests_per_s_4_clients"].get<double>(), requests);
  return 0;
}

}  // namespace
}  // namespace tandem

int main(int argc, char** argv) { return tandem::run(argc > 1 ? std::atoi(argv[1]) : 200); }
