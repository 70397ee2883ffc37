// tandem serve on loopback, with dit-small-sized DiTs (one training step: speed does not depend
// on training):
//   roundtrip [requests]  round-trip overhead (client wall time minus the policy's own inference)
//                         for an 8-D state plus two 224 x 224 x 3 images, from tandem's C++
//                         RemotePolicy and an openpi-style Python client; requests/s with 4
//                         Python clients at once
//   batching [requests]   requests/s of 1 and 4 concurrent clients (4 as threads of one Python
//                         process, as 4 Python processes and as threads of tandem's C++ client)
//                         one at a time, in batches and on two inference threads, side by side,
//                         unsteered and steered (M = 16 + pull; a quarter of the requests)
//   batching-rounds [requests [rounds [threads max-batch window-ms]]]
//                         4 clients of each kind, one at a time against a batched setting (by
//                         default 2 2 1, the best measured on 2 cores), alternated for `rounds`
//                         rounds (7), unsteered and steered: both settings' median requests/s,
//                         the ratios' median and range, the share of requests batched
//   io-threads-rounds [requests [rounds]]
//                         one network thread against two, one at a time and batched (2 2 1),
//                         the four alternated for `rounds` rounds (8), unsteered, 4 clients of
//                         each kind: medians, ratios, rounds in which one thread batched faster
//   batching-in-process [requests]
//                         the same requests without server or clients: time per request one
//                         at a time and in ForwardBatches of 2 and 4, on one thread (the ceiling of
//                         what batching can give a served request)
//   hostile               a 50 MB list frame and a 64 MiB array against a state policy: time to
//                         refusal and the server's peak memory, at the policy's frame size and
//                         with the frame limit raised to 128 MiB (the decoder's own bounds)
//   fuzz [seconds]        mutated frames for `seconds` (and at least 100 000): crashes, RSS
//
//   build/default/bench/tandem_serve_bench MODE [N]  (batching-rounds: as above)

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <thread>

#include "tandem/core/error.hpp"
#include "tandem/core/statistics.hpp"
#include "tandem/policy/forward_batch.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/policy/trainer.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/runtime/openpi_client.hpp"
#include "tandem/runtime/remote_policy.hpp"
#include "tandem/serve/policy_server.hpp"
#include "tandem/steering/fk_steering.hpp"
#include "tandem/wire/msgpack_numpy.hpp"
#include "tandem/wire/observation_schema.hpp"

namespace tandem {
namespace {

constexpr int kSide = 224;

// the robot at rest every request and window here shows: eef_pos, eef_quat (identity), gripper
Eigen::RowVectorXf rest_state() {
  Eigen::RowVectorXf s(kStateDim);
  s << 0.3F, 0.0F, 0.4F, 0, 0, 0, 1, 1;
  return s;
}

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
    w.states.row(i) = rest_state();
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

// dit-small-sized: the preset's network, an 8-D state (eef_pos, eef_quat, gripper) and, with
// `cameras`, two 224 x 224 images; trained one step (the figures need its shape, not its skill)
Policy bench_policy(bool cameras) {
  RunConfig c = run_config_from_json(
      read_config_file(std::filesystem::path(TANDEM_SOURCE_DIR) / "configs" / "dit-small.yaml"));
  c.policy.window.obs_horizon = 1;
  c.policy.window.state_keys = {"eef_pos", "eef_quat", "gripper"};
  c.policy.window.image_keys = {};
  WindowSet w = camera_windows(8);
  if (cameras) {
    c.policy.window.image_keys = {"front_image", "wrist_image"};
    c.policy.serve_keys = {{"observation/state", "state"},
                           {"observation/image", "front_image"},
                           {"observation/wrist_image", "wrist_image"},
                           {"prompt", "prompt"}};
  } else {
    w.images.clear();
    w.image_frames.clear();
  }
  c.train.steps = 1;
  c.train.batch_size = 4;
  Trainer trainer(c, w, {}, {});
  return trainer.policy();
}

// this process's resident memory now and at its peak (bytes)
std::pair<std::size_t, std::size_t> rss_bytes() {
  std::ifstream in("/proc/self/status");
  std::string line;
  std::size_t now = 0, peak = 0;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) now = std::stoul(line.substr(6)) * 1024;
    if (line.rfind("VmHWM:", 0) == 0) peak = std::stoul(line.substr(6)) * 1024;
  }
  return {now, peak};
}

serve::ServerConfig any_port(serve::ServerConfig config) {
  config.port = 0;
  return config;
}

// a server for `served` on a free port, run on its own thread for the object's lifetime
class Serving {
 public:
  Serving(std::shared_ptr<const serve::ServedPolicy> served, serve::ServerConfig config)
      : server_(std::move(served), any_port(std::move(config))),
        thread_([this] { server_.run(); }) {}
  ~Serving() {
    server_.stop();
    thread_.join();
  }
  Serving(const Serving&) = delete;
  Serving& operator=(const Serving&) = delete;
  [[nodiscard]] unsigned short port() const { return server_.port(); }
  [[nodiscard]] serve::ServerStats stats() const { return server_.stats(); }

 private:
  serve::PolicyServer server_;
  std::thread thread_;
};

// what `script` (in bench/) printed as JSON
nlohmann::json python_json(const std::string& script, const std::string& arguments) {
  const std::string out = std::filesystem::temp_directory_path() / "tandem-serve-bench.json";
  const std::string command = fmt::format("{} {}/bench/{} {} > {}", TANDEM_PYTHON,
                                          TANDEM_SOURCE_DIR, script, arguments, out);
  if (std::system(command.c_str()) != 0) throw Error(script + " " + arguments + " failed");
  std::ifstream in(out);
  return nlohmann::json::parse(in);
}

// bench/serve_hardening.py's answer
nlohmann::json client(const std::string& arguments) {
  return python_json("serve_hardening.py", arguments);
}

// bench_policy(false)'s observation (one frame of the rest state), encoded as
// RemotePolicy encodes what `tandem run --remote` sends, for the schema the server announced
std::string rest_observation(const nlohmann::json& metadata) {
  PolicyObservation obs;
  obs.states = rest_state();
  obs.reference = RobotState::from_vector(rest_state().transpose().cast<double>());
  wire::MessageWriter w;
  wire::ObservationSchema::from_metadata(metadata).encode(obs, "", w);
  return w.bytes();
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// the calling thread's CPU time (s)
double thread_cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + (static_cast<double>(t.tv_nsec) * 1e-9);
}

// what serve_hardening.py's throughput measures, with tandem's own C++ client (what
// `tandem run --remote` uses) on `clients` threads: requests/s, the median policy time and the
// clients' CPU time per request
nlohmann::json cpp_throughput(unsigned short port, int clients, int requests) {
  const std::string url = fmt::format("ws://127.0.0.1:{}", port);
  std::vector<std::vector<double>> policy_ms(static_cast<std::size_t>(clients));
  std::vector<double> cpu_s(static_cast<std::size_t>(clients));
  std::vector<std::unique_ptr<OpenpiClient>> connections;
  for (int c = 0; c < clients; ++c) {
    connections.push_back(std::make_unique<OpenpiClient>(url));
    (void)connections.back()->infer(rest_observation(connections.back()->metadata()));  // warm-up
  }
  const auto start = std::chrono::steady_clock::now();
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c) {
    threads.emplace_back([&, c] {
      OpenpiClient& connection = *connections[static_cast<std::size_t>(c)];
      const std::string frame = rest_observation(connection.metadata());
      const double cpu = thread_cpu_s();
      for (int i = 0; i < requests; ++i) {
        const std::string reply = connection.infer(frame);
        const wire::Message m = wire::decode_message(
            std::span(reinterpret_cast<const std::uint8_t*>(reply.data()), reply.size()));
        policy_ms[static_cast<std::size_t>(c)].push_back(
            std::get<double>(m.at("policy_timing/infer_ms")));
      }
      cpu_s[static_cast<std::size_t>(c)] = thread_cpu_s() - cpu;
    });
  }
  for (std::thread& t : threads) t.join();
  const double elapsed = seconds_since(start);
  std::vector<double> all;
  for (const auto& p : policy_ms) all.insert(all.end(), p.begin(), p.end());
  double cpu = 0.0;
  for (const double s : cpu_s) cpu += s;
  return {{"requests_per_s", static_cast<double>(all.size()) / elapsed},
          {"policy_ms_median", median(all)},
          {"client_cpu_ms_per_request", 1e3 * cpu / static_cast<double>(all.size())}};
}

// batching's ceiling: requests sampled in process, one at a time and in ForwardBatches
int batching_in_process(int requests) {
  set_compute_threads(1);
  const Policy policy = bench_policy(false);
  SteeringConfig steer;
  steer.base_outside_basin = false;
  const FkSteering steering(Basins(0.05, {Basin{Eigen::Vector3d(0.3, 0.0, 0.4), 0.5, 50}}), steer);
  PolicyObservation obs;
  obs.states = rest_state();
  obs.reference = RobotState::from_vector(rest_state().transpose().cast<double>());
  fmt::print(
      "| steering | batch | ms per request | one at a time / batched |\n"
      "|---|---|---|---|\n");
  for (const bool steered : {false, true}) {
    const FkSteering* s = steered ? &steering : nullptr;
    const int n = std::max(steered ? requests / 4 : requests, 4);  // at least one batch of 4
    Rng rng(1);
    for (int i = 0; i < 10; ++i) (void)sample_decision(*policy.bind(obs), s, obs.reference, rng);
    const auto start = std::chrono::steady_clock::now();
    for (int i = 0; i < n; ++i) (void)sample_decision(*policy.bind(obs), s, obs.reference, rng);
    const double alone = seconds_since(start) / n;
    fmt::print("| {} | 1 | {:.3f} | 1.00 |\n", steered ? "M = 16 + pull" : "none", alone * 1e3);
    for (const int batch : {2, 4}) {
      {
        std::vector<Rng> rngs;
        for (int k = 0; k < batch; ++k) rngs.emplace_back(static_cast<std::uint64_t>(k));
        std::vector<ForwardBatch::Job> jobs;
        for (int k = 0; k < batch; ++k) {
          jobs.emplace_back([&, k](ForwardBatch::Seat seat) {
            (void)sample_decision(*seat.bind(policy, obs), s, obs.reference,
                                  rngs[static_cast<std::size_t>(k)]);
          });
        }
        const auto begin = std::chrono::steady_clock::now();
        for (int i = 0; i < n / batch; ++i) ForwardBatch(policy).run(jobs);
        const double each = seconds_since(begin) / (n / batch * batch);
        fmt::print("| {} | {} | {:.3f} | {:.2f} |\n", steered ? "M = 16 + pull" : "none", batch,
                   each * 1e3, alone / each);
        std::fflush(stdout);
      }
    }
  }
  return 0;
}

struct BatchSetting {
  int threads, max_batch;
  double window_ms;
  int io_threads = serve::ServerConfig{}.io_threads;
};

// requests/s (and the rest of what the clients report) of `clients` clients, `how` they are run
// (threads of one Python process: "", Python processes: " processes", tandem's C++ client: " C++")
nlohmann::json served_throughput(const std::shared_ptr<const serve::ServedPolicy>& served,
                                 const BatchSetting& setting, int clients, const std::string& how,
                                 int requests) {
  serve::ServerConfig config;
  config.inference_threads = setting.threads;
  config.max_batch = setting.max_batch;
  config.batch_window_ms = setting.window_ms;
  config.io_threads = setting.io_threads;
  const Serving serving(served, config);
  nlohmann::json r =
      how == " C++"
          ? cpp_throughput(serving.port(), clients, requests)
          : client(fmt::format("throughput {} {} {}{}", serving.port(), clients, requests, how));
  const serve::ServerStats stats = serving.stats();
  r["batched_share"] =
      stats.requests > 0 ? static_cast<double>(stats.batched) / static_cast<double>(stats.requests)
                         : 0.0;
  return r;
}

// `policy` served unsteered, or steered with M = 16 and the pull (inside the basin for every
// request the benches send)
std::shared_ptr<const serve::ServedPolicy> bench_served(const Policy& policy, bool steered) {
  SteeringConfig steer;
  steer.base_outside_basin = false;
  const FkSteering steering(Basins(0.05, {Basin{Eigen::Vector3d(0.3, 0.0, 0.4), 0.5, 50}}), steer);
  return std::make_shared<const serve::ServedPolicy>(
      policy, steered ? std::optional<FkSteering>(steering) : std::nullopt, serve::ServeOptions{});
}

// a steered request costs about 8 unsteered ones: runs of steered requests send a quarter
int requests_per_run(int requests, bool steered) {
  return steered ? std::max(requests / 4, 1) : requests;
}

// the ratios' base: one request at a time on one inference thread
const BatchSetting kOneAtATime{1, 1, 0.0};
// the best setting measured on 2 cores (no other beat it beyond the noise: docs/benchmarks.md)
const BatchSetting kBestBatching{2, 2, 1.0};

int batching(int requests) {
  set_compute_threads(1);
  const Policy policy = bench_policy(false);
  // one at a time first (the ratios' base); batches on one inference thread; two threads
  const std::vector<BatchSetting> settings = {kOneAtATime, {1, 4, 0.0},   {1, 4, 3.0}, {2, 1, 0.0},
                                              {2, 2, 0.0}, kBestBatching, {2, 4, 0.0}};
  fmt::print(
      "| steering | clients | --inference-threads | --max-batch | --batch-window-ms | requests/s "
      "| / one at a time | policy time per request, median (ms) | client CPU per request (ms) |\n"
      "|---|---|---|---|---|---|---|---|---|\n");
  // four clients as threads of one Python process, as four processes (robots of their own), and
  // as threads of tandem's C++ client (what a robot running `tandem run --remote` sends)
  const std::vector<std::pair<int, std::string>> groups = {
      {1, ""}, {4, ""}, {4, " processes"}, {4, " C++"}};
  for (const bool steered : {false, true}) {
    const auto served = bench_served(policy, steered);
    for (const auto& [clients, how] : groups) {
      double base = 0.0;
      for (const BatchSetting& setting : settings) {
        const nlohmann::json r =
            served_throughput(served, setting, clients, how, requests_per_run(requests, steered));
        const double rate = r["requests_per_s"].get<double>();
        if (base == 0.0) base = rate;
        fmt::print("| {} | {}{} | {} | {} | {:g} | {:.1f} | {:.2f} | {:.1f} | {:.2f} |\n",
                   steered ? "M = 16 + pull" : "none", clients, how, setting.threads,
                   setting.max_batch, setting.window_ms, rate, rate / base,
                   r["policy_ms_median"].get<double>(),
                   r["client_cpu_ms_per_request"].get<double>());
        std::fflush(stdout);
      }
    }
  }
  return 0;
}

// A batched setting against one at a time, alternated (ABBA) for `rounds` rounds: a shared
// machine's speed drifts by more than batching's margin over minutes, so one pair of runs in
// sequence can say either; the median of the rounds' ratios says which holds.
int batching_rounds(int requests, int rounds, const BatchSetting& batched_setting) {
  set_compute_threads(1);
  const Policy policy = bench_policy(false);
  const std::vector<std::string> groups = {"", " processes", " C++"};
  fmt::print(
      "| steering | clients | rounds | one at a time (requests/s, median) | --inference-threads {} "
      "--max-batch {} --batch-window-ms {:g} (requests/s, median) | ratio: median | ratio: min - "
      "max | requests sampled in batches (median) |\n|---|---|---|---|---|---|---|---|\n",
      batched_setting.threads, batched_setting.max_batch, batched_setting.window_ms);
  for (const bool steered : {false, true}) {
    const auto served = bench_served(policy, steered);
    for (const std::string& how : groups) {
      std::vector<double> base;
      std::vector<double> best;
      std::vector<double> ratio;
      std::vector<double> batched_share;
      for (int round = 0; round < rounds; ++round) {
        const auto measure = [&](const BatchSetting& setting) {
          return served_throughput(served, setting, 4, how, requests_per_run(requests, steered));
        };
        nlohmann::json one;
        nlohmann::json batched;
        if (round % 2 == 0) {
          one = measure(kOneAtATime);
          batched = measure(batched_setting);
        } else {
          batched = measure(batched_setting);
          one = measure(kOneAtATime);
        }
        base.push_back(one.at("requests_per_s").get<double>());
        best.push_back(batched.at("requests_per_s").get<double>());
        ratio.push_back(best.back() / base.back());
        batched_share.push_back(batched.at("batched_share").get<double>());
      }
      fmt::print("| {} | 4{} | {} | {:.1f} | {:.1f} | {:.2f} | {:.2f} - {:.2f} | {:.0f} % |\n",
                 steered ? "M = 16 + pull" : "none", how.empty() ? " Python threads" : how, rounds,
                 median(base), median(best), median(ratio),
                 *std::min_element(ratio.begin(), ratio.end()),
                 *std::max_element(ratio.begin(), ratio.end()), 100.0 * median(batched_share));
      std::fflush(stdout);
    }
  }
  return 0;
}

// One network thread against two, one at a time and batched (kBestBatching), the four settings
// alternated for `rounds` rounds (forwards, then backwards), unsteered, 4 clients of each kind:
// what the default io_threads rests on.
int io_threads_rounds(int requests, int rounds) {
  set_compute_threads(1);
  const auto served = bench_served(bench_policy(false), false);
  const std::vector<BatchSetting> settings = {
      {1, 1, 0.0, 1}, {2, 2, 1.0, 1}, {1, 1, 0.0, 2}, {2, 2, 1.0, 2}};
  fmt::print(
      "| clients | rounds | one at a time, 1 / 2 io threads (requests/s, median) | batched, 1 / 2 "
      "io threads | ratio, 1 / 2 io threads (median) | ratio, 1 io thread: min - max | batched "
      "faster with 1 io thread |\n|---|---|---|---|---|---|---|\n");
  for (const std::string& how : std::vector<std::string>{"", " processes", " C++"}) {
    std::vector<std::vector<double>> rate(settings.size());
    std::vector<double> ratio_one, ratio_two;
    int faster = 0;
    for (int round = 0; round < rounds; ++round) {
      std::vector<double> r(settings.size());
      for (std::size_t k = 0; k < settings.size(); ++k) {
        const std::size_t i = round % 2 == 0 ? k : settings.size() - 1 - k;
        r[i] = served_throughput(served, settings[i], 4, how, requests)
                   .at("requests_per_s")
                   .get<double>();
        rate[i].push_back(r[i]);
      }
      ratio_one.push_back(r[1] / r[0]);
      ratio_two.push_back(r[3] / r[2]);
      faster += r[1] > r[3] ? 1 : 0;
    }
    fmt::print(
        "| 4{} | {} | {:.1f} / {:.1f} | {:.1f} / {:.1f} | {:.2f} / {:.2f} | {:.2f} - {:.2f} | {} "
        "of {} |\n",
        how.empty() ? " Python threads" : how, rounds, median(rate[0]), median(rate[2]),
        median(rate[1]), median(rate[3]), median(ratio_one), median(ratio_two),
        *std::min_element(ratio_one.begin(), ratio_one.end()),
        *std::max_element(ratio_one.begin(), ratio_one.end()), faster, rounds);
    std::fflush(stdout);
  }
  return 0;
}

int hostile() {
  set_compute_threads(1);
  const auto served = bench_served(bench_policy(false), false);
  fmt::print(
      "| frame | server frame limit | answer after (ms) | client send (ms) | answer after the "
      "last byte (ms) | peak RSS before -> after (MB) | answer |\n|---|---|---|---|---|---|---|\n");
  for (const std::size_t limit : {std::size_t{0}, std::size_t{128} << 20}) {
    serve::ServerConfig config;
    config.max_frame_bytes = limit;
    const Serving serving(served, config);
    for (const char* kind : {"list", "bin"}) {
      const auto before = rss_bytes().second;
      const nlohmann::json r = client(fmt::format("hostile {} {}", serving.port(), kind));
      const auto after = rss_bytes().second;
      const double answer_ms = r["refused_after_ms"].get<double>();
      const double send_ms = r["send_ms"].get<double>();
      fmt::print("| {} ({:.1f} MB) | {} | {:.1f} | {:.1f} | {:.1f} | {:.0f} -> {:.0f} | {} |\n",
                 kind == std::string("list") ? "50 M-item list" : "64 MiB array",
                 r["bytes"].get<double>() / 1e6,
                 limit ? fmt::format("{} MiB", limit >> 20)
                       : fmt::format("policy's ({} bytes)", served->schema().frame_bytes()),
                 answer_ms, send_ms, std::max(0.0, answer_ms - send_ms), before / 1e6, after / 1e6,
                 r["text"].is_string() ? r["text"].get<std::string>() : "-");
      std::fflush(stdout);
    }
  }
  return 0;
}

int fuzz(double seconds) {
  set_compute_threads(1);
  const auto served = bench_served(bench_policy(false), false);
  serve::ServerConfig config;
  config.max_connections = 64;
  const Serving serving(served, config);
  const auto before = rss_bytes();
  const nlohmann::json r = client(fmt::format("fuzz {} {} 100000", serving.port(), seconds));
  const auto after = rss_bytes();
  const serve::ServerStats s = serving.stats();
  fmt::print(
      "fuzz: {} mutated frames in {:.0f} s: {} replies, {} error frames, {} dropped connections, "
      "{} text frames that are not UTF-8; "
      "server: {} connections, {} replies, {} errors (no crash); RSS {:.0f} -> {:.0f} MB, peak "
      "{:.0f} -> {:.0f} MB\n",
      r["frames"].get<int>(), r["seconds"].get<double>(), r["replies"].get<int>(),
      r["errors"].get<int>(), r["closed"].get<int>(), r["invalid_text"].get<int>(), s.connections,
      s.requests, s.errors, before.first / 1e6, after.first / 1e6, before.second / 1e6,
      after.second / 1e6);
  return 0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? -1.0 : v[v.size() / 2];
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v.empty() ? -1.0 : v[static_cast<std::size_t>(q * (v.size() - 1))];
}

int roundtrip(int requests) {
  set_compute_threads(1);
  const auto served = bench_served(bench_policy(true), false);
  const Serving serving(served, serve::ServerConfig{});
  const std::string url = fmt::format("ws://127.0.0.1:{}", serving.port());

  // tandem's own client
  RemotePolicy remote(url);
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
    (void)remote.decide(history, {}, rng);
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    if (i < 10) continue;  // warm-up
    totals.push_back(ms);
    overheads.push_back(ms - remote.last_infer_ms());
  }

  // an openpi-style Python client: the same observation, msgpack-numpy, websocket-client
  const nlohmann::json py =
      python_json("serve_roundtrip.py", fmt::format("{} {}", serving.port(), requests));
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

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "roundtrip";
  const double n = argc > 2 ? std::atof(argv[2]) : 0.0;
  try {
    if (mode == "roundtrip") return tandem::roundtrip(n > 0 ? static_cast<int>(n) : 200);
    if (mode == "batching") return tandem::batching(n > 0 ? static_cast<int>(n) : 200);
    if (mode == "batching-rounds" && (argc <= 4 || argc == 7)) {
      const long rounds = argc > 3 ? std::strtol(argv[3], nullptr, 10) : 7;
      tandem::BatchSetting setting = tandem::kBestBatching;
      if (argc == 7) setting = {std::atoi(argv[4]), std::atoi(argv[5]), std::atof(argv[6])};
      if (rounds >= 1 && rounds <= 1000) {
        return tandem::batching_rounds(n >= 1 ? static_cast<int>(n) : 200, static_cast<int>(rounds),
                                       setting);
      }
    }
    if (mode == "io-threads-rounds" && argc <= 4) {
      const long rounds = argc > 3 ? std::strtol(argv[3], nullptr, 10) : 8;
      if (rounds >= 1 && rounds <= 1000)
        return tandem::io_threads_rounds(n >= 1 ? static_cast<int>(n) : 200,
                                         static_cast<int>(rounds));
    }
    if (mode == "batching-in-process")
      return tandem::batching_in_process(n > 0 ? static_cast<int>(n) : 800);
    if (mode == "hostile") return tandem::hostile();
    if (mode == "fuzz") return tandem::fuzz(n > 0 ? n : 600.0);
  } catch (const std::exception& e) {
    fmt::print(stderr, "tandem_serve_bench: {}\n", e.what());
    return 1;
  }
  fmt::print(stderr,
             "usage: tandem_serve_bench roundtrip|batching|batching-in-process|hostile|fuzz [N]\n"
             "       tandem_serve_bench batching-rounds [N [ROUNDS (1-1000) [THREADS MAX_BATCH "
             "WINDOW_MS]]]\n"
             "       tandem_serve_bench io-threads-rounds [N [ROUNDS (1-1000)]]\n");
  return 2;
}
