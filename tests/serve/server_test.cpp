// tandem serve: sessions, the openpi wire protocol with a Python client, failure behaviour,
// concurrent load, the CLI's signal handling, and RemotePolicy against LocalPolicy.

#include <arpa/inet.h>
#include <fmt/format.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>

#include "oracle.hpp"
#include "policy/synthetic_data.hpp"
#include "serve/client_runner.hpp"
#include "tandem/control/aligner.hpp"
#include "tandem/control/safety_filter.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/forward_batch.hpp"
#include "tandem/policy/row_linear.hpp"
#include "tandem/policy/trainer.hpp"
#include "tandem/runtime/local_policy.hpp"
#include "tandem/runtime/openpi_client.hpp"
#include "tandem/runtime/remote_policy.hpp"
#include "tandem/serve/best_of_n_proxy.hpp"
#include "tandem/serve/inference_queue.hpp"
#include "tandem/serve/policy_server.hpp"
#include "tandem/serve/session.hpp"

extern char** environ;

namespace tandem::serve {
namespace {

namespace fs = std::filesystem;

struct Trained {
  fs::path file;  // the synthetic dataset
  fs::path run;   // a tiny DiT trained on it
};

// tiny DiTs, trained once per test program: state eef_pos, gripper, hand_pos (7 values), or the
// keys the simulator also has (eef_pos, gripper) for closed-loop rollouts
const Trained& trained(bool simulator_keys = false) {
  const auto train = [](bool sim_keys) {
    const fs::path dir = test::temp_dir();
    Trained t{test::write_dataset(dir, 3, 40), dir / "run"};
    RunConfig c = test::tiny_config(PolicyType::kDit);
    c.train.steps = 60;
    if (sim_keys) c.policy.window.state_keys = {"eef_pos", "gripper"};
    TrainingData data = load_training_data(t.file, c.policy);
    Trainer(c, data.train, data.valid, data.dataset).run(t.run);
    return t;
  };
  static const Trained synthetic = train(false);
  static const Trained sim = train(true);
  return simulator_keys ? sim : synthetic;
}

// the observation of dataset window `index`
PolicyObservation window(const Policy& policy, const fs::path& file, int index) {
  const Dataset dataset(file);
  const WindowSet w = make_windows(dataset, dataset.demos(), policy.config().window, file.string());
  return window_observation(w, index, {});
}

wire::Message message(const PolicyObservation& obs, std::int64_t frames, std::int64_t dim) {
  wire::Message m;
  m["observation/state"] = wire::NdArray::from_floats(
      std::span<const float>(obs.states.data(), static_cast<std::size_t>(obs.states.size())),
      {frames, dim});
  m["prompt"] = std::string("hand over");
  const double identity[4] = {0.0, 0.0, 0.0, 1.0};  // the measured orientation [qx qy qz qw]
  m["observation/eef_quat"] =
      wire::NdArray::from_doubles(std::span<const double>(identity, 4), {4});
  return m;
}

nlohmann::json state_rows(const PolicyObservation& obs, int frames) {
  nlohmann::json rows = nlohmann::json::array();
  const auto dim = obs.states.size() / frames;
  for (int h = 0; h < frames; ++h) {
    std::vector<float> row(obs.states.data() + h * dim, obs.states.data() + (h + 1) * dim);
    rows.push_back(row);
  }
  return rows;
}

// what the server's safety filter makes of an absolute chunk for a robot at `from`
ActionChunk filtered(const ActionChunk& absolute, const RobotState& from) {
  SafetyFilter filter(ServeOptions{}.limits, ServeOptions{}.control_period(10.0));
  filter.reset(from);
  ActionChunk out = absolute;
  for (Eigen::Index h = 0; h < absolute.rows(); ++h)
    out.row(h) = filter.filter(absolute.row(h).transpose()).command.transpose();
  return out;
}

// a server on a free port, served by a background thread for the test's lifetime
class RunningServer {
 public:
  RunningServer(std::shared_ptr<const Endpoint> served, ServerConfig config = {}) {
    config.port = 0;
    server_ = std::make_unique<PolicyServer>(std::move(served), std::move(config));
    thread_ = std::thread([this] { server_->run(); });
  }
  ~RunningServer() {
    server_->stop();
    thread_.join();
  }
  PolicyServer& operator*() { return *server_; }
  PolicyServer* operator->() { return server_.get(); }

 private:
  std::unique_ptr<PolicyServer> server_;
  std::thread thread_;
};

std::shared_ptr<const ServedPolicy> served(const fs::path& run, ServeOptions options = {}) {
  return std::make_shared<const ServedPolicy>(Policy::load(run), std::nullopt, options);
}

// tests/serve/openpi_client.py's case `name` against `server` (serving the trained test policy),
// with the server's port and a valid two-frame state window added to `arguments`
nlohmann::json run_case(RunningServer& server, const std::string& name,
                        nlohmann::json arguments = nlohmann::json::object()) {
  const Trained& t = trained();
  arguments["port"] = server->port();
  arguments["state"] = state_rows(window(Policy::load(t.run), t.file, 2), 2);
  return test::run_client(name, arguments);
}

TEST(Session, ChunkRepliesAreTheAbsoluteSampleOfTheSameSeed) {
  const Trained& t = trained();
  const Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 5);
  ServeOptions options;
  options.seed = 5;
  const ServedPolicy s(Policy::load(t.run), std::nullopt, options);
  Session session(s);
  const SessionReply r = session.infer(message(obs, 2, 7));
  Rng rng(5);
  const ActionChunk expected =
      filtered(to_absolute(sample_base(*policy.bind(obs), rng), policy.mask(), obs.reference),
               obs.reference);
  ASSERT_EQ(r.actions.rows(), 8);
  EXPECT_LT((r.actions - expected).cwiseAbs().maxCoeff(), 1e-9) << r.actions << "\n" << expected;
  EXPECT_EQ(r.request, 1);
  EXPECT_EQ(r.aligned_start, 1);
  EXPECT_EQ(r.reward, -1.0);

  const nlohmann::json m = s.metadata();
  EXPECT_EQ(m["action_horizon"], 8);
  EXPECT_EQ(m["action_dim"], 8);
  EXPECT_EQ(m["tandem_version"], TANDEM_VERSION);
  EXPECT_EQ(m["execution"]["mode"], "chunk");
  EXPECT_EQ(m["steering"]["steer"], false);
  EXPECT_EQ(m["observation_shapes"]["observation/state"],
            (nlohmann::json{{"shape", {2, 7}}, {"dtype", "<f4"}}));
  EXPECT_EQ(m["observation_shapes"]["prompt"]["dtype"], "str");
  EXPECT_EQ(m["state_widths"], (nlohmann::json{{"eef_pos", 3}, {"gripper", 1}, {"hand_pos", 3}}));
}

TEST(Session, ServeKeysFromTheCheckpointMapWireKeysToStateAndCameras) {
  const fs::path dir = test::temp_dir();
  const fs::path file = test::write_dataset(dir, 2, 30, kStateDim, 12);
  RunConfig c = test::tiny_config(PolicyType::kFlow);
  c.train.steps = 20;
  c.policy.window.image_keys = {"scene_image"};
  c.policy.serve_keys = {{"robot/state", "state"}, {"robot/camera", "scene_image"}};
  TrainingData data = load_training_data(file, c.policy);
  Trainer(c, data.train, data.valid, data.dataset).run(dir / "run");
  const Policy policy = Policy::load(dir / "run");
  ServeOptions options;
  options.seed = 2;
  const ServedPolicy s(Policy::load(dir / "run"), std::nullopt, options);
  const nlohmann::json shapes = s.metadata()["observation_shapes"];
  EXPECT_EQ(shapes, (nlohmann::json{{"robot/state", {{"shape", {2, 7}}, {"dtype", "<f4"}}},
                                    {"robot/camera", {{"shape", {2, 12, 12, 3}}, {"dtype", "|u1"}}},
                                    {"observation/eef_quat", {{"shape", {4}}, {"dtype", "<f4"}}}}))
      << shapes;
  const Dataset dataset(file);
  const WindowSet w = make_windows(dataset, dataset.demos(), policy.config().window, file.string());
  const PolicyObservation obs = window_observation(w, 4, {"scene_image"});
  wire::Message m;
  m["robot/state"] = wire::NdArray::from_floats(
      std::span<const float>(obs.states.data(), static_cast<std::size_t>(obs.states.size())),
      {2, 7});
  m["robot/camera"] = wire::NdArray{"|u1", {2, 12, 12, 3}, obs.images[0].pixels};
  const float identity[4] = {0.0F, 0.0F, 0.0F, 1.0F};
  m["observation/eef_quat"] = wire::NdArray::from_floats(std::span<const float>(identity, 4), {4});
  Session session(s);
  const SessionReply r = session.infer(m);
  Rng rng(2);
  const ActionChunk expected =
      filtered(to_absolute(sample_base(*policy.bind(obs), rng), policy.mask(), obs.reference),
               obs.reference);
  EXPECT_LT((r.actions - expected).cwiseAbs().maxCoeff(), 1e-9);
  m.erase("robot/camera");
  EXPECT_THROW((void)session.infer(m), ProtocolError);
}

TEST(Session, ExecutorRepliesStartAtTheAlignedStepAfterThePreviousCommand) {
  const Trained& t = trained();
  const Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 9);
  ServeOptions options;
  options.seed = 11;
  options.t_exec = 4;
  const ServedPolicy s(Policy::load(t.run), std::nullopt, options);
  EXPECT_EQ(s.metadata()["action_horizon"], 4);
  EXPECT_EQ(s.metadata()["execution"]["mode"], "executor");
  Session session(s);
  const SessionReply first = session.infer(message(obs, 2, 7));
  const SessionReply second = session.infer(message(obs, 2, 7));
  Rng rng(11);
  const ActionChunk a1 =
      to_absolute(sample_base(*policy.bind(obs), rng), policy.mask(), obs.reference);
  const ActionChunk a2 =
      to_absolute(sample_base(*policy.bind(obs), rng), policy.mask(), obs.reference);
  EXPECT_EQ(first.aligned_start, 1);
  EXPECT_LT((first.actions.leftCols(3) - a1.topRows(4).leftCols(3)).cwiseAbs().maxCoeff(), 1e-9);
  const int t_s = align_chunk(a2.topRows(4), first.actions.row(3).head<3>().transpose(), 3);
  EXPECT_EQ(second.aligned_start, t_s);
  ASSERT_EQ(second.actions.rows(), 4);
  for (int i = 0; i < 4; ++i) {
    const int h = std::min(t_s + i, 8);
    EXPECT_LT((second.actions.row(i).head<3>() - a2.row(h - 1).head<3>()).cwiseAbs().maxCoeff(),
              1e-9)
        << "row " << i;
  }
  EXPECT_EQ(second.request, 2);
  options.t_exec = 9;
  EXPECT_THROW(ServedPolicy(Policy::load(t.run), std::nullopt, options), ConfigError);
}

// openpi clients keep one connection across episodes: after a reset the robot is elsewhere, and
// the safety filter must measure from where it is, not from the previous reply's last target
TEST(Session, ExecutorRepliesAreLimitedFromTheObservedRobotAtEveryRequest) {
  const Trained& t = trained();
  const Policy policy = Policy::load(t.run);
  PolicyObservation obs = window(policy, t.file, 9);
  ServeOptions options;
  options.seed = 11;
  options.t_exec = 4;
  options.speed = 1.5;
  const ServedPolicy s(Policy::load(t.run), std::nullopt, options);
  // announced: the speed limit and what it allows per command at 1.5 x 10 Hz
  const nlohmann::json safety = s.metadata()["safety"];
  EXPECT_DOUBLE_EQ(safety["max_linear_speed_m_s"].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(safety["per_command"]["max_step_m"].get<double>(), 1.0 / 15.0);
  EXPECT_EQ(safety["orientation_from"], "observation/eef_quat");
  EXPECT_EQ(safety["workspace_max"], nlohmann::json::array({1.0, 1.0, 1.5}));
  Session session(s);
  (void)session.infer(message(obs, 2, 7));
  // the robot was put back 0.5 m away (both frames of the observation: x is entry 0 of 7)
  PolicyObservation moved = obs;
  moved.states(0, 0) -= 0.5F;
  moved.states(0, 7) -= 0.5F;
  const Eigen::Vector3d observed(moved.states(0, 7), moved.states(0, 8), moved.states(0, 9));
  const SessionReply after_reset = session.infer(message(moved, 2, 7));
  EXPECT_EQ(after_reset.aligned_start, 1);  // a first chunk: nothing to align with
  EXPECT_LE((after_reset.actions.row(0).head<3>().transpose() - observed).norm(),
            options.limits.max_linear_speed_m_s / 15.0 + 1e-9);
  // and an observed state outside the box is refused on any request, not only the first
  PolicyObservation outside = obs;
  outside.states(0, 7) = 5.0F;
  EXPECT_THROW((void)session.infer(message(outside, 2, 7)), SafetyError);
}

// a policy whose state has no eef_quat: the rotation limit starts from the orientation the
// client measured (observation/eef_quat), never from the chunk's own first row
TEST(Session, TheRotationLimitStartsFromTheMeasuredOrientation) {
  const Trained& t = trained();
  const Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 9);
  const ServedPolicy s(Policy::load(t.run), std::nullopt, ServeOptions{});
  Session session(s);
  wire::Message m = message(obs, 2, 7);
  const Eigen::Quaterniond measured(Eigen::AngleAxisd(1.2, Eigen::Vector3d::UnitZ()));
  const double xyzw[4] = {measured.x(), measured.y(), measured.z(), measured.w()};
  m["observation/eef_quat"] = wire::NdArray::from_doubles(std::span<const double>(xyzw, 4), {4});
  const SessionReply r = session.infer(m);
  const double per_command = SafetyLimits{}.max_angular_speed_rad_s / 10.0;
  for (Eigen::Index h = 0; h < r.actions.rows(); ++h) {
    const Eigen::Quaterniond q(r.actions(h, kQw), r.actions(h, kQx), r.actions(h, kQy),
                               r.actions(h, kQz));
    // row h is at most h + 1 commands' rotation from the measurement
    EXPECT_LE(q.angularDistance(measured), per_command * static_cast<double>(h + 1) + 1e-9) << h;
  }
  m.erase("observation/eef_quat");
  try {
    (void)session.infer(m);
    ADD_FAILURE() << "a request without the measured orientation was served";
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("observation/eef_quat"), std::string::npos) << e.what();
  }
  // a numpy scalar is not a quaternion
  m["observation/eef_quat"] = wire::NdArray::from_doubles(std::span<const double>(xyzw, 1), {});
  EXPECT_THROW((void)session.infer(m), ProtocolError);
  const double zero[4] = {0.0, 0.0, 0.0, 0.0};
  m["observation/eef_quat"] = wire::NdArray::from_doubles(std::span<const double>(zero, 4), {4});
  EXPECT_THROW((void)session.infer(m), ProtocolError);
}

TEST(Session, ObservationsThatDoNotFitNameTheKeyAndTheExpectedShape) {
  const Trained& t = trained();
  const ServedPolicy s(Policy::load(t.run), std::nullopt, {});
  const PolicyObservation obs = window(s.policy(), t.file, 3);
  const auto error = [&](const wire::Message& m) {
    try {
      Session session(s);
      (void)session.infer(m);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(error({{"prompt", std::string("x")}})
                .find("observation has no \"observation/state\" (expected <f4 with shape [2, 7]); "
                      "its keys: prompt"),
            std::string::npos);
  EXPECT_NE(error(message(obs, 1, 14)).find("has shape [1, 14], expected [2, 7]"),
            std::string::npos);
  wire::Message m = message(obs, 2, 7);
  std::get<wire::NdArray>(m["observation/state"]).dtype = "<i4";
  EXPECT_NE(error(m).find("has dtype <i4, expected <f4 or <f8"), std::string::npos);
  PolicyObservation bad = obs;
  bad.states(0, 9) = std::numeric_limits<float>::quiet_NaN();
  EXPECT_NE(error(message(bad, 2, 7)).find("non-finite value (nan) in frame 1, entry 2"),
            std::string::npos)
      << error(message(bad, 2, 7));
  PolicyObservation far = obs;
  far.states(0, 7) = 5.0F;  // the newest eef_pos x, 4 m outside the workspace box
  EXPECT_NE(error(message(far, 2, 7)).find("workspace"), std::string::npos)
      << error(message(far, 2, 7));
}

TEST(Server, AnOpenpiClientGetsTheSameActionsAsTandemSample) {
  const Trained& t = trained();
  ServeOptions options;
  options.seed = 4;
  RunningServer server(served(t.run, options));
  const Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 5);
  const nlohmann::json r =
      test::run_client("roundtrip", {{"port", server->port()}, {"state", state_rows(obs, 2)}});
  EXPECT_EQ(r["dtype"], "<f8");
  EXPECT_EQ(r["shape"], nlohmann::json::array({8, 8}));
  EXPECT_EQ(r["keys"],
            nlohmann::json::array({"actions", "policy_timing", "server_timing", "tandem"}));
  EXPECT_GT(r["server_infer_ms"].get<double>(), 0.0);
  EXPECT_GE(r["server_infer_ms"].get<double>(), r["policy_infer_ms"].get<double>());
  EXPECT_EQ(r["metadata"]["action_horizon"], 8);
  EXPECT_EQ(r["metadata"]["observation_shapes"]["observation/state"]["shape"],
            nlohmann::json::array({2, 7}));

  const test::CliResult sample = test::run_cli("sample --policy " + t.run.string() + " --dataset " +
                                               t.file.string() + " --index 5 --seed 4");
  ASSERT_EQ(sample.exit_code, 0) << sample.output;
  // the CSV's absolute positions with its orientation and gripper, through the same filter
  std::istringstream csv(sample.output);
  std::string line;
  std::getline(csv, line);
  ASSERT_EQ(line, "dx,dy,dz,qx,qy,qz,qw,g,x,y,z");
  ActionChunk sampled(8, kStateDim);
  for (int h = 0; h < 8; ++h) {
    ASSERT_TRUE(std::getline(csv, line));
    std::vector<double> v;
    std::stringstream cells(line);
    for (std::string cell; std::getline(cells, cell, ',');) v.push_back(std::stod(cell));
    ASSERT_EQ(v.size(), 11U) << line;
    sampled.row(h) << v[8], v[9], v[10], v[3], v[4], v[5], v[6], v[7];
  }
  const ActionChunk expected = filtered(sampled, obs.reference);
  for (int h = 0; h < 8; ++h) {
    for (int c = 0; c < kStateDim; ++c)
      EXPECT_NEAR(r["actions"][h][c].get<double>(), expected(h, c), 1e-6) << h << ", " << c;
  }
}

TEST(Server, EachBadRequestGetsAnErrorFrameAndCode1011AndOthersKeepBeingServed) {
  const Trained& t = trained();
  ServerConfig config;
  config.max_frame_bytes = 1 << 20;
  config.request_timeout_s = 1.0;
  RunningServer server(served(t.run), config);
  const nlohmann::json r = run_case(server, "failures", {{"too_large_bytes", 2 << 20}});
  const std::map<std::string, std::string> expected{
      {"malformed", "malformed msgpack"},
      {"wrong_dtype", "\"observation/state\" has dtype <i8, expected <f4 or <f8"},
      {"wrong_shape", "\"observation/state\" has shape [1, 7], expected [2, 7]"},
      {"missing_key", "observation has no \"observation/state\""},
      {"nan", "non-finite value (nan) in frame 1, entry 0"},
      {"too_large", "frame too large: more than the limit of 1048576 bytes"},
      {"text_frame", "expects binary msgpack frames"},
      {"not_a_map", "must be a msgpack map"},
      // the bytes that are not UTF-8 come back as U+FFFD, so that the text frame is valid
      {"invalid_utf8_key", "its keys: obs\xEF\xBF\xBD\xEF\xBF\xBD"},
      {"stall", "request stalled"},
  };
  for (const auto& [name, text] : expected) {
    const nlohmann::json& c = r[name];
    ASSERT_TRUE(c["text"].is_string()) << name << ": " << c.dump();
    EXPECT_NE(c["text"].get<std::string>().find(text), std::string::npos)
        << name << ": " << c["text"];
    EXPECT_EQ(c["code"], 1011) << name;
    EXPECT_EQ(c["after"], nlohmann::json::array({8, 8})) << name;
  }
  EXPECT_EQ(r["disconnect"]["after"], nlohmann::json::array({8, 8}));
  EXPECT_EQ(server->stats().errors, expected.size());
  EXPECT_EQ(server->stats().requests, expected.size() + 1);  // the good request after each case
}

TEST(Server, FourConcurrentClientsGet500RepliesEachInOrder) {
  const Trained& t = trained();
  for (const int threads : {1, 2}) {  // batches on one inference thread, then side by side on two
    ServerConfig config;
    config.inference_threads = threads;
    config.io_threads = threads;  // and the network's handlers on one thread, then on two
    RunningServer server(served(t.run), config);
    const nlohmann::json r = run_case(server, "load", {{"clients", 4}, {"requests", 500}});
    for (const auto& c : r["clients"]) {
      EXPECT_EQ(c["failures"], 0) << threads << " threads: " << c.dump();
      EXPECT_TRUE(c["ordered"].get<bool>()) << threads << " threads: " << c.dump();
      EXPECT_TRUE(c["own"].get<bool>()) << threads << " threads: " << c.dump();
    }
    EXPECT_EQ(server->stats().requests, 2000U);
    EXPECT_EQ(server->stats().connections, 4U);
    EXPECT_EQ(server->stats().errors, 0U);
    std::cout << "load, " << threads
              << " inference thread(s): " << r["requests_per_s"].get<double>() << " requests/s\n";
  }
}

TEST(Server, AnApiKeyIsCheckedAtTheUpgradeWith401ForAMissingOrWrongKey) {
  const Trained& t = trained();
  ServerConfig config;
  config.api_key = "s3cret-key";
  std::vector<std::string> log;
  std::mutex log_mutex;
  config.log = [&](const std::string& line) {
    std::lock_guard lock(log_mutex);
    log.push_back(line);
  };
  RunningServer server(served(t.run), config);
  const nlohmann::json r = run_case(server, "auth", {{"api_key", "s3cret-key"}});
  EXPECT_EQ(r["none"], 401);
  EXPECT_EQ(r["wrong"], 401);
  EXPECT_EQ(r["prefix"], 401);
  EXPECT_EQ(r["right"], nlohmann::json::array({8, 8}));
  EXPECT_EQ(server->stats().refused, 3U);
  EXPECT_EQ(server->stats().connections, 1U);
  {
    std::lock_guard lock(log_mutex);  // not held below: the server logs through it
    const auto refusals = std::count_if(log.begin(), log.end(), [](const std::string& l) {
      return l.find("refused (401)") != std::string::npos;
    });
    EXPECT_EQ(refusals, 3);
  }

  // tandem's own client sends the key the way openpi's does
  EXPECT_NO_THROW(
      RemotePolicy(fmt::format("ws://127.0.0.1:{}", server->port()), 10.0, "s3cret-key"));
  try {
    RemotePolicy remote(fmt::format("ws://127.0.0.1:{}", server->port()), 10.0, "wrong");
    ADD_FAILURE() << "a wrong key was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("HTTP 401"), std::string::npos) << e.what();
  }
}

TEST(Server, ConnectionsBeyondTheCapGet503AndAFreedSlotIsReused) {
  const Trained& t = trained();
  ServerConfig config;
  config.max_connections = 2;
  RunningServer server(served(t.run), config);
  const nlohmann::json r = run_case(server, "capacity", {{"max_connections", 2}});
  EXPECT_EQ(r["over"], 503);
  EXPECT_EQ(r["after"], nlohmann::json::array({8, 8}));
  EXPECT_GE(server->stats().refused, 1U);
}

// a TCP connection to 127.0.0.1:port that waits at most `timeout_s` in recv()
int open_tcp(unsigned short port, double timeout_s) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_port = htons(port);
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || connect(fd, reinterpret_cast<const sockaddr*>(&address), sizeof address) != 0)
    throw Error("test: cannot connect");
  timeval wait{static_cast<time_t>(timeout_s),
               static_cast<suseconds_t>(1e6 * (timeout_s - std::floor(timeout_s)))};
  setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &wait, sizeof wait);
  return fd;
}

TEST(Server, IdleSocketsBeyondTheTcpCapAreClosedAtOnceAndTheServerRecovers) {
  const Trained& t = trained();
  ServerConfig config;
  config.max_connections = 1;  // TCP connections: 4 x 1 + 16 = 20
  RunningServer server(served(t.run), config);
  std::vector<int> idle;
  for (int i = 0; i < 20; ++i) idle.push_back(open_tcp(server->port(), 0.2));
  const int over = open_tcp(server->port(), 5.0);
  char byte = 0;
  EXPECT_EQ(recv(over, &byte, 1, 0), 0);  // closed by the server, not timed out
  close(over);
  EXPECT_EQ(recv(idle.back(), &byte, 1, 0), -1);  // still waiting for its HTTP request
  for (const int fd : idle) close(fd);
  // once the server has seen them go, a client gets in
  std::optional<OpenpiClient> client;
  for (int attempt = 0; attempt < 100 && !client; ++attempt) {
    try {
      client.emplace(fmt::format("ws://127.0.0.1:{}", server->port()), 2.0);
    } catch (const Error&) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  ASSERT_TRUE(client.has_value());
  EXPECT_EQ(client->metadata()["action_horizon"], 8);
  EXPECT_GE(server->stats().refused, 1U);
}

TEST(Server, AClientThatAnswersPingsButSendsNothingIsClosedAtTheIdleTimeout) {
  const Trained& t = trained();
  ServerConfig config;
  config.idle_timeout_s = 1.0;
  RunningServer server(served(t.run), config);
  const nlohmann::json r = run_case(server, "idle");
  EXPECT_EQ(r["code"], 1000) << r.dump();  // closed by the server, not dropped
  EXPECT_GE(r["pings"].get<int>(), 1) << r.dump();
}

TEST(Server, StaleObservationsAreRefusedWhenTheyCarryATimestamp) {
  const Trained& t = trained();
  ServerConfig config;
  config.max_staleness_ms = 1000.0;
  RunningServer server(served(t.run), config);
  const nlohmann::json r = run_case(server, "stale");
  EXPECT_EQ(r["fresh"]["shape"], nlohmann::json::array({8, 8})) << r.dump();
  EXPECT_EQ(r["absent"]["shape"], nlohmann::json::array({8, 8})) << r.dump();
  ASSERT_TRUE(r["old"]["text"].is_string()) << r.dump();
  EXPECT_NE(r["old"]["text"].get<std::string>().find("stale observation: measured 5"),
            std::string::npos)
      << r.dump();
  EXPECT_NE(r["ahead"]["text"].get<std::string>().find("ahead of the server's clock"),
            std::string::npos)
      << r.dump();
}

TEST(Server, AFiftyMegabyteFrameIsRefusedAtThePolicysFrameSize) {
  const Trained& t = trained();
  RunningServer server(served(t.run));  // max_frame_bytes 0: the policy's observation size
  const std::size_t limit = server->max_frame_bytes();
  EXPECT_EQ(limit, ServedPolicy(Policy::load(t.run), std::nullopt, {}).schema().frame_bytes());
  EXPECT_LT(limit, 128u << 10);
  const nlohmann::json r = run_case(server, "hostile");
  ASSERT_TRUE(r["text"].is_string()) << r.dump();
  EXPECT_NE(r["text"].get<std::string>().find(
                fmt::format("frame too large: more than the limit of {} bytes", limit)),
            std::string::npos)
      << r.dump();
  EXPECT_EQ(r["code"], 1011);
  EXPECT_EQ(r["after"], nlohmann::json::array({8, 8}));
}

TEST(InferenceQueue, RefusesJobsBeyondItsCapacityAndRunsTheRestInOrder) {
  const Policy policy = Policy::load(trained().run);
  std::mutex gate;
  std::unique_lock hold(gate);  // the first job blocks the worker until released
  std::vector<int> ran;
  std::mutex ran_mutex;
  std::atomic<bool> started{false};
  // a job that blocks the worker until the gate opens, then jobs 1 and 2 waiting behind it
  const auto fill = [&](InferenceQueue& queue) {
    started = false;
    ASSERT_TRUE(queue.post([&](ForwardBatch::Seat) {
      started = true;
      std::lock_guard wait(gate);
      std::lock_guard lock(ran_mutex);
      ran.push_back(0);
    }));
    while (!started) std::this_thread::yield();
    EXPECT_EQ(queue.waiting(), 0U);
    for (int i = 1; i <= 2; ++i) {
      EXPECT_TRUE(queue.post([&, i](ForwardBatch::Seat) {
        std::lock_guard lock(ran_mutex);
        ran.push_back(i);
      }));
    }
    EXPECT_EQ(queue.waiting(), 2U);
  };
  {
    InferenceQueue queue(2, &policy);
    fill(queue);
    EXPECT_FALSE(queue.post([&](ForwardBatch::Seat) { ran.push_back(99); }));  // full: refused
    hold.unlock();
  }  // the destructor runs what was queued
  EXPECT_EQ(ran, (std::vector<int>{0, 1, 2}));
  // a server's shutdown drops what still waits and runs only what is running
  ran.clear();
  {
    std::unique_lock block(gate);
    InferenceQueue queue(2, &policy);
    fill(queue);
    std::thread stopping([&] { queue.shut_down(); });
    while (queue.waiting() > 0) std::this_thread::yield();
    block.unlock();
    stopping.join();
    EXPECT_FALSE(queue.post([&](ForwardBatch::Seat) { ran.push_back(99); }));  // shut down
  }
  EXPECT_EQ(ran, (std::vector<int>{0}));
  EXPECT_THROW(InferenceQueue(0, &policy), ConfigError);
  EXPECT_THROW(InferenceQueue(4, &policy, {.max_batch = 0}), ConfigError);
  EXPECT_THROW(InferenceQueue(4, nullptr, {.max_batch = 2}), ConfigError);  // nothing to share
  EXPECT_THROW(InferenceQueue(4, &policy, {.workers = 0}), ConfigError);
}

// the first job waits for the second to finish: two workers run them side by side, one worker
// runs the second only after the first gave up waiting
TEST(InferenceQueue, TwoWorkersRunTwoJobsAtTheSameTime) {
  for (const int workers : {1, 2}) {
    std::mutex mutex;
    std::condition_variable changed;
    bool second_done = false;
    bool first_saw_second = false;
    {
      InferenceQueue queue(4, nullptr, {.workers = workers});
      ASSERT_TRUE(queue.post([&](ForwardBatch::Seat) {
        std::unique_lock lock(mutex);
        first_saw_second = changed.wait_for(lock, std::chrono::seconds(workers == 1 ? 1 : 30),
                                            [&] { return second_done; });
      }));
      ASSERT_TRUE(queue.post([&](ForwardBatch::Seat) {
        {
          std::lock_guard lock(mutex);
          second_done = true;
        }
        changed.notify_all();
      }));
    }
    EXPECT_EQ(first_saw_second, workers == 2) << workers << " worker(s)";
    EXPECT_TRUE(second_done);
  }
}

// the batch window ends once every client that could send has its job in: two senders, two
// jobs, one batch of both (the window itself would end after a second)
TEST(InferenceQueue, TheWindowEndsOnceEverySenderHasAJobIn) {
  const Policy policy = Policy::load(trained().run);
  std::atomic<int> consulted{0};
  std::atomic<int> done{0};
  InferenceQueue queue(4, &policy, {.max_batch = 4, .window_ms = 1000.0, .senders = [&] {
                                      ++consulted;
                                      return std::size_t{2};
                                    }});
  for (int i = 0; i < 2; ++i) ASSERT_TRUE(queue.post([&](ForwardBatch::Seat) { ++done; }));
  while (done < 2) std::this_thread::yield();
  EXPECT_EQ(queue.batched(), 2U);
  EXPECT_GT(consulted, 0);
}

// a sender that goes away ends a window its job can no longer join: two senders, one job, then
// one sender; the job runs before the 1 s window could have run out (a worker that missed the
// change would wait it out)
TEST(InferenceQueue, ASenderGoingAwayEndsTheWindow) {
  const Policy policy = Policy::load(trained().run);
  std::atomic<std::size_t> senders{2};
  std::atomic<int> consulted{0};
  std::atomic<bool> done{false};
  InferenceQueue queue(4, &policy, {.max_batch = 4, .window_ms = 1000.0, .senders = [&] {
                                      ++consulted;
                                      return senders.load();
                                    }});
  ASSERT_TRUE(queue.post([&](ForwardBatch::Seat) { done = true; }));
  while (consulted == 0) std::this_thread::yield();  // the worker gathers
  const auto start = std::chrono::steady_clock::now();
  senders = 1;
  queue.senders_changed();
  while (!done) std::this_thread::yield();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(900));
}

// four clients' steered requests sampled together: one network call per denoising step for all
// of them, and every reply what serving them one at a time gives, bit for bit where
// row_linear's kernel runs (to float rounding elsewhere)
TEST(ForwardBatch, FourSteeredRequestsInOneBatchEqualOneAtATime) {
  const Trained& t = trained();
  SteeringConfig sc;
  sc.particles = 8;
  sc.base_outside_basin = false;  // the M-particle path for every request
  const ServedPolicy served_policy(
      Policy::load(t.run),
      FkSteering(Basins(0.05, {Basin{Eigen::Vector3d(0.0, 0.0, 0.2), 0.3, 50}}), sc), {});
  const Policy& policy = served_policy.policy();
  std::vector<wire::Message> messages;
  for (int c = 0; c < 4; ++c) messages.push_back(message(window(policy, t.file, 2 + 7 * c), 2, 7));
  std::deque<Session> alone, together;
  for (int c = 0; c < 4; ++c) {
    alone.emplace_back(served_policy);
    together.emplace_back(served_policy);
  }
  for (int round = 0; round < 2; ++round) {  // the second round continues each session
    std::vector<SessionReply> expected, got(4);
    for (int c = 0; c < 4; ++c) expected.push_back(alone[c].infer(messages[c]));
    ForwardBatch batch(policy);
    std::vector<ForwardBatch::Job> jobs;
    for (int c = 0; c < 4; ++c) {
      jobs.emplace_back([&, c](ForwardBatch::Seat seat) {
        got[c] = together[c].infer(messages[c], std::move(seat));
      });
    }
    batch.run(jobs);
    EXPECT_EQ(batch.calls(), policy.config().diffusion.inference_steps);
    for (int c = 0; c < 4; ++c) {
      ASSERT_EQ(got[c].actions.rows(), expected[c].actions.rows());
      EXPECT_GE(got[c].reward, 0.0);  // steered
      if (row_linear_available()) {
        EXPECT_EQ(got[c].actions, expected[c].actions) << "client " << c << ", round " << round;
        EXPECT_EQ(got[c].reward, expected[c].reward);
      } else {
        // another particle chosen, another RNG stream or steering mixed up would differ by far
        // more than float rounding (measured ~1e-7 m)
        EXPECT_LT((got[c].actions - expected[c].actions).cwiseAbs().maxCoeff(), 1e-6)
            << "client " << c << ", round " << round;
        EXPECT_NEAR(got[c].reward, expected[c].reward, 1e-6);
      }
    }
  }

  // a request that fails before sampling returns at once: the other is not kept waiting, and the
  // batch reports the failure after both ran
  ForwardBatch batch(policy);
  wire::Message broken = messages[0];
  broken.erase("observation/state");
  Session failing_session(served_policy), ok_session(served_policy);
  SessionReply ok;
  std::vector<ForwardBatch::Job> jobs = {
      [&](ForwardBatch::Seat seat) { (void)failing_session.infer(broken, std::move(seat)); },
      [&](ForwardBatch::Seat seat) { ok = ok_session.infer(messages[1], std::move(seat)); }};
  EXPECT_THROW(batch.run(jobs), ProtocolError);
  EXPECT_EQ(ok.actions.rows(), 8);

  // a seat's sampler samples inside its job only, and a job cannot start a batch of its own
  std::unique_ptr<Sampler> escaped;
  std::vector<ForwardBatch::Job> nested = {[&](ForwardBatch::Seat seat) {
    escaped = seat.bind(policy, window(policy, t.file, 3));
    std::vector<ForwardBatch::Job> inner = {[](ForwardBatch::Seat) {}};
    EXPECT_THROW(ForwardBatch(policy).run(inner), ConfigError);
  }};
  batch.run(nested);
  Rng rng(1);
  EXPECT_THROW((void)sample_base(*escaped, rng), ConfigError);
}

std::string url_of(RunningServer& server) {
  return fmt::format("ws://127.0.0.1:{}", server->port());
}

wire::Message decoded(const std::string& frame) {
  return wire::decode_message(std::span<const std::uint8_t>(
      reinterpret_cast<const std::uint8_t*>(frame.data()), frame.size()));
}

ActionChunk actions_of(const wire::Message& reply) {
  const auto& a = std::get<wire::NdArray>(reply.at("actions"));
  const std::vector<double> v = a.to_doubles("actions");
  return Eigen::Map<const ActionChunk>(v.data(), a.shape[0], a.shape[1]);
}

// An endpoint for the server's own behaviour: it answers every observation with {"ok": true}
class OkEndpoint : public Endpoint {
 public:
  struct Handler : RequestHandler {
    std::string reply(const wire::Message&, std::span<const std::uint8_t>,
                      ForwardBatch::Seat) override {
      wire::MessageWriter w;
      w.map(1);
      w.key("ok");
      w.json(true);
      return w.bytes();
    }
  };
  nlohmann::json metadata() const override { return {{"action_horizon", 1}}; }
  std::size_t frame_bytes() const override { return 1 << 20; }
  wire::DecodeLimits decode_limits() const override { return {}; }
};

// a one-value observation frame, for endpoints that read none
std::string tiny_observation() {
  wire::MessageWriter w;
  w.map(1);
  w.key("observation/state");
  w.array(wire::NdArray::from_doubles(std::vector<double>{0.1}, {1}));
  return w.bytes();
}

// an endpoint that cannot open a handler (here once, as when memory runs out): that client gets
// the error, the server goes on serving the next
TEST(Server, AHandlerThatCannotBeOpenedRefusesItsClientOnly) {
  class FailsOnce final : public OkEndpoint {
   public:
    std::unique_ptr<RequestHandler> open() const override {
      if (!failed_.exchange(true)) throw std::runtime_error("no memory for a session");
      return std::make_unique<Handler>();
    }

   private:
    mutable std::atomic<bool> failed_{false};
  };
  std::vector<std::string> log;
  std::mutex log_mutex;
  ServerConfig config;
  config.log = [&](const std::string& line) {
    const std::lock_guard lock(log_mutex);
    log.push_back(line);
  };
  RunningServer server(std::make_shared<const FailsOnce>(), config);
  EXPECT_THROW(OpenpiClient{url_of(server)}, Error);  // the error frame instead of the metadata
  OpenpiClient next(url_of(server));
  EXPECT_EQ(decoded(next.infer(tiny_observation())).count("ok"), 1U);
  EXPECT_EQ(server->stats().errors, 1U);
  const std::lock_guard lock(log_mutex);
  EXPECT_TRUE(std::any_of(log.begin(), log.end(), [](const std::string& line) {
    return line.find("internal error: no memory for a session") != std::string::npos;
  }));
}

// a client that leaves ends the batch window of the others (InferenceQueue::senders_changed
// through the server): a request waits in a 1 s window for the other open connection, which
// closes; the request is answered soon after, not when the window runs out
TEST(Server, AClientThatLeavesEndsTheBatchWindowOfTheOthers) {
  const Trained& t = trained();
  ServerConfig config;
  config.max_batch = 4;
  config.batch_window_ms = 1000.0;
  RunningServer server(served(t.run), config);
  const Policy policy = Policy::load(t.run);
  wire::MessageWriter writer;
  served(t.run)->schema().encode(window(policy, t.file, 5), "hand over", writer);
  auto leaving = std::make_unique<OpenpiClient>(url_of(server));
  OpenpiClient asking(url_of(server));
  const auto sent = std::chrono::steady_clock::now();
  std::thread request([&] { (void)asking.infer(writer.bytes()); });
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // the request waits for company
  leaving.reset();
  request.join();
  EXPECT_LT(std::chrono::steady_clock::now() - sent, std::chrono::milliseconds(900));
}

TEST(Proxy, AnswersWithTheBestOfNUpstreamChunksPulledTowardTheBasin) {
  const Trained& t = trained();
  ServeOptions options;
  options.seed = 9;
  RunningServer upstream(served(t.run, options));
  RunningServer reference(served(t.run, options));  // the same seed: the same replies, in order
  const Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 5);
  wire::MessageWriter writer;
  served(t.run)->schema().encode(obs, "hand over", writer);
  const std::string frame = writer.bytes();

  // the four chunks the proxy's upstream connection will answer with
  constexpr int kSamples = 4;
  std::vector<ActionChunk> chunks;
  {
    OpenpiClient direct(url_of(reference));
    for (int i = 0; i < kSamples; ++i) chunks.push_back(actions_of(decoded(direct.infer(frame))));
  }
  // a basin around the robot that holds every chunk's end, so that each scores above 0
  const Eigen::Vector3d robot = obs.reference.pose.position;
  double reach = 0.0;
  for (const ActionChunk& c : chunks)
    reach = std::max(reach, (c.row(7).head<3>().transpose() - robot).norm());
  const Basins basins(0.05, {Basin{robot, 2.0 * reach + 0.01, 50}});
  SteeringConfig steering;
  steering.pull = true;
  ProxyOptions po;
  po.upstream = url_of(upstream);
  po.samples = kSamples;
  RunningServer front(std::make_shared<const BestOfNProxy>(FkSteering(basins, steering), po));

  OpenpiClient client(url_of(front));
  EXPECT_EQ(client.metadata()["action_horizon"], 8);  // the upstream's metadata, passed on
  EXPECT_EQ(client.metadata()["tandem_proxy"]["samples"], kSamples);
  const wire::Message reply = decoded(client.infer(frame));

  // the highest r, computed here from each chunk's end
  const BasinReward reward(basins, steering.reward);
  std::vector<RewardTerms> terms;
  for (const ActionChunk& c : chunks)
    terms.push_back(reward.evaluate(c.row(7).head<3>(), robot, 0));
  const auto best = static_cast<int>(
      std::max_element(terms.begin(), terms.end(),
                       [](const auto& a, const auto& b) { return a.total() < b.total(); }) -
      terms.begin());
  ASSERT_GT(terms[static_cast<std::size_t>(best)].total(), 0.0);
  const auto worst = std::min_element(terms.begin(), terms.end(), [](const auto& a, const auto& b) {
    return a.total() < b.total();
  });
  ASSERT_LT(worst->total(), terms[static_cast<std::size_t>(best)].total());  // a choice to make
  EXPECT_EQ(std::get<std::int64_t>(reply.at("tandem_proxy/chosen")), best);
  EXPECT_NEAR(std::get<double>(reply.at("tandem_proxy/reward")),
              terms[static_cast<std::size_t>(best)].total(), 1e-12);
  EXPECT_EQ(std::get<std::int64_t>(reply.at("tandem/request")), best + 1);  // passed through
  EXPECT_TRUE(reply.contains("policy_timing/infer_ms"));
  // w = r_curr (max_l r_traj r_drift)^p; positions (1 - w) pos + w B; the rest as upstream sent
  double best_traj_drift = 0.0;
  for (const RewardTerms& r : terms) best_traj_drift = std::max(best_traj_drift, r.traj * r.drift);
  const double w = terms[0].curr * std::pow(best_traj_drift, steering.p);
  EXPECT_NEAR(std::get<double>(reply.at("tandem_proxy/pull_weight")), w, 1e-12);
  ASSERT_GT(w, 0.0);
  const ActionChunk got = actions_of(reply);
  const ActionChunk& picked = chunks[static_cast<std::size_t>(best)];
  ASSERT_EQ(got.rows(), 8);
  for (int h = 0; h < 8; ++h) {
    const Eigen::Vector3d expected = (1.0 - w) * picked.row(h).head<3>().transpose() + w * robot;
    EXPECT_LT((got.row(h).head<3>().transpose() - expected).norm(), 1e-12) << h;
    EXPECT_EQ(got.row(h).tail<5>(), picked.row(h).tail<5>()) << h;
  }

  // an openpi-style Python client sees the upstream's reply keys and the proxy's
  const nlohmann::json r = run_case(front, "roundtrip");
  EXPECT_EQ(r["keys"], nlohmann::json::array({"actions", "policy_timing", "server_timing", "tandem",
                                              "tandem_proxy"}));
  EXPECT_EQ(r["shape"], nlohmann::json::array({8, 8}));
  EXPECT_EQ(r["metadata"]["tandem_proxy"]["samples"], kSamples);

  // an observation without the position: the proxy names the key and its flag
  wire::MessageWriter bad;
  bad.map(1);
  bad.key("prompt");
  bad.string("hand over");
  try {
    OpenpiClient other(url_of(front));
    (void)other.infer(bad.bytes());
    ADD_FAILURE() << "an observation without a position was forwarded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no numpy array \"observation/state\""), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--position-key"), std::string::npos) << e.what();
  }
  // a position sent as a plain list (which no array header check sees) that is too short
  wire::MessageWriter short_list;
  short_list.map(1);
  short_list.key("observation/state");
  short_list.json({0.1});
  try {
    OpenpiClient other(url_of(front));
    (void)other.infer(short_list.bytes());
    ADD_FAILURE() << "a one-number position was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(
                  "\"observation/state\" has dtype <f8 and shape [1], expected a float32 or "
                  "float64 array [D] or [H, D] with D >= 3"),
              std::string::npos)
        << e.what();
  }
  // the pull moved the upstream's filtered targets: the proxy promises no server-side filter
  EXPECT_EQ(client.metadata()["safety"]["server_applies"], nlohmann::json::array());
  // an upstream that is not there: a clear error at start
  ProxyOptions nowhere = po;
  nowhere.upstream = "ws://127.0.0.1:1";
  nowhere.upstream_timeout_s = 2.0;
  EXPECT_THROW(BestOfNProxy(FkSteering(basins, steering), nowhere), Error);
  nowhere.samples = 0;
  EXPECT_THROW(BestOfNProxy(FkSteering(basins, steering), nowhere), ConfigError);
}

// an upstream that answers every observation with the same actions, or with an error
class FixedUpstream final : public Endpoint {
 public:
  explicit FixedUpstream(ActionChunk actions, std::string failure = {})
      : actions_(std::move(actions)), failure_(std::move(failure)) {}
  nlohmann::json metadata() const override { return {{"action_horizon", actions_.rows()}}; }
  std::size_t frame_bytes() const override { return 1 << 20; }
  wire::DecodeLimits decode_limits() const override { return {}; }
  std::unique_ptr<RequestHandler> open() const override {
    struct Handler final : RequestHandler {
      const ActionChunk& actions;
      const std::string& failure;
      Handler(const ActionChunk& a, const std::string& f) : actions(a), failure(f) {}
      std::string reply(const wire::Message&, std::span<const std::uint8_t>,
                        ForwardBatch::Seat) override {
        if (!failure.empty()) throw Error(failure);
        wire::MessageWriter w;
        w.map(1);
        w.key("actions");
        w.array(wire::NdArray::from_doubles(std::span(actions.data(), actions.size()),
                                            {actions.rows(), actions.cols()}));
        return w.bytes();
      }
    };
    return std::make_unique<Handler>(actions_, failure_);
  }

 private:
  ActionChunk actions_;
  std::string failure_;
};

// A handler that takes its time to end, as the proxy's does with an upstream that does not
// answer its close: the server ends it off the network thread, so that a second client is served
// (on the one io thread) while the first one's handler is still ending
TEST(Server, AHandlerThatTakesTimeToEndDoesNotHoldUpOtherClients) {
  struct Ending {
    std::mutex mutex;
    std::condition_variable changed;
    bool started = false, released = false;
  };
  class SlowToEnd final : public OkEndpoint {
   public:
    explicit SlowToEnd(Ending& ending) : ending_(ending) {}
    std::unique_ptr<RequestHandler> open() const override {
      struct Slow final : Handler {
        Ending& ending;
        explicit Slow(Ending& e) : ending(e) {}
        ~Slow() override {
          std::unique_lock lock(ending.mutex);
          ending.started = true;
          ending.changed.notify_all();
          // bounded: a server that ends handlers on its io thread fails the test, not hangs it
          ending.changed.wait_for(lock, std::chrono::seconds(30), [&] { return ending.released; });
        }
      };
      return std::make_unique<Slow>(ending_);
    }

   private:
    Ending& ending_;
  };
  Ending ending;
  ServerConfig config;
  config.io_threads = 1;
  RunningServer server(std::make_shared<const SlowToEnd>(ending), config);
  const std::string frame = tiny_observation();
  { (void)OpenpiClient(url_of(server)).infer(frame); }  // the first client comes and goes
  {
    std::unique_lock lock(ending.mutex);
    ASSERT_TRUE(
        ending.changed.wait_for(lock, std::chrono::seconds(30), [&] { return ending.started; }));
  }
  // the second connects, is answered and leaves while the first handler still ends
  EXPECT_NO_THROW({
    OpenpiClient second(url_of(server), 10.0);
    EXPECT_EQ(decoded(second.infer(frame)).count("ok"), 1U);
  });
  {
    const std::lock_guard lock(ending.mutex);
    ending.released = true;
  }
  ending.changed.notify_all();
}

TEST(Proxy, RefusesNanInAnyUpstreamColumnAndPassesOnlyAnErrorsLastLine) {
  ActionChunk actions = ActionChunk::Zero(8, kStateDim);
  actions.col(kQw).setOnes();
  actions(2, kQx) = std::numeric_limits<double>::quiet_NaN();  // not a position column
  RunningServer upstream(std::make_shared<const FixedUpstream>(actions));
  ProxyOptions po;
  po.upstream = url_of(upstream);
  po.samples = 2;
  const Basins basins(0.05, {Basin{Eigen::Vector3d::Zero(), 0.5, 50}});
  RunningServer front(std::make_shared<const BestOfNProxy>(FkSteering(basins, {}), po));
  wire::MessageWriter w;
  w.map(1);
  w.key("observation/state");
  w.array(wire::NdArray::from_doubles(std::vector<double>{0.1, 0.0, 0.3}, {3}));
  OpenpiClient client(url_of(front));
  try {
    (void)client.infer(w.bytes());
    ADD_FAILURE() << "a chunk with NaN was passed on";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("sent NaN/Inf actions"), std::string::npos) << e.what();
  }
  // an upstream's traceback reaches the client as its last line only
  RunningServer failing(std::make_shared<const FixedUpstream>(
      actions,
      "Traceback (most recent call last):\n  File \"serve.py\", line 9\nValueError: "
      "no image\n"));
  po.upstream = url_of(failing);
  RunningServer front2(std::make_shared<const BestOfNProxy>(FkSteering(basins, {}), po));
  OpenpiClient client2(url_of(front2));
  try {
    (void)client2.infer(w.bytes());
    ADD_FAILURE() << "an upstream error was not passed on";
  } catch (const ServerError& e) {
    EXPECT_NE(e.text().find("answered with an error: ValueError: no image"), std::string::npos)
        << e.text();
    EXPECT_EQ(e.text().find("Traceback"), std::string::npos) << e.text();
  }
}

TEST(Server, TheCliAnswersHealthChecksAndStopsCleanlyOnSigtermAndSigint) {
  const Trained& t = trained();
  for (const int signal : {SIGTERM, SIGINT}) {
    const fs::path log = fs::path(test::temp_dir()) / "serve.log";
    const std::string command = std::string(TANDEM_CLI) + " serve --policy " + t.run.string() +
                                " --port 0 > " + log.string() + " 2>&1";
    // through exec, so that SIGTERM reaches tandem itself rather than a shell
    const std::string script = "exec " + command;
    const char* argv[] = {"/bin/sh", "-c", script.c_str(), nullptr};
    pid_t pid = 0;
    ASSERT_EQ(posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ), 0);
    int port = 0;
    for (int i = 0; i < 600 && port == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      const std::string text = test::read_text(log);
      const auto at = text.find("listening on ws://127.0.0.1:");
      if (at != std::string::npos) port = std::stoi(text.substr(at + 28));
    }
    ASSERT_GT(port, 0) << "tandem serve did not start";
    const Policy policy = Policy::load(t.run);
    const nlohmann::json r = test::run_client(
        "health", {{"port", port}, {"state", state_rows(window(policy, t.file, 2), 2)}});
    EXPECT_EQ(r["status"], 200);
    EXPECT_EQ(r["body"], "OK\n");
    EXPECT_EQ(r["shape"], nlohmann::json::array({8, 8}));
    EXPECT_EQ(r["version"], TANDEM_VERSION);
    ASSERT_EQ(::kill(pid, signal), 0);
    int status = 0;
    ASSERT_EQ(::waitpid(pid, &status, 0), pid);
    const std::string text = test::read_text(log);
    EXPECT_TRUE(WIFEXITED(status)) << text;
    EXPECT_EQ(WEXITSTATUS(status), 0) << text;
    EXPECT_NE(text.find("stopped: 1 connections, 1 replies, 0 errors"), std::string::npos) << text;
  }
}

// the two frames of a window of the synthetic policy (eef_pos, gripper, hand_pos) as a history
std::deque<ObservationFrame> frames_of(const PolicyObservation& obs) {
  std::deque<ObservationFrame> history;
  for (int h = 0; h < 2; ++h) {
    ObservationFrame f;
    f.time = 0.1 * h;
    const float* s = obs.states.data() + 7 * h;
    f.features["eef_pos"] = Eigen::Map<const Eigen::VectorXf>(s, 3);
    f.features["gripper"] = Eigen::Map<const Eigen::VectorXf>(s + 3, 1);
    f.features["hand_pos"] = Eigen::Map<const Eigen::VectorXf>(s + 4, 3);
    f.robot = obs.reference;
    history.push_back(f);
  }
  return history;
}

TEST(RemotePolicy, MatchesTheLocalPolicyAndReportsServerErrors) {
  const Trained& t = trained();
  ServeOptions options;
  options.seed = 9;
  RunningServer server(served(t.run, options));
  RemotePolicy remote(fmt::format("ws://127.0.0.1:{}", server->port()));
  EXPECT_EQ(remote.horizon(), 8);
  EXPECT_EQ(remote.mask(), ActionMask());
  EXPECT_TRUE(remote.cameras().empty());

  Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 6);
  std::deque<ObservationFrame> history = frames_of(obs);
  Rng unused(0), rng(9);
  const ChunkDecision r = remote.decide(history, {}, unused);
  LocalPolicy local(std::move(policy), std::nullopt);
  const ChunkDecision l = local.decide(history, {}, rng);
  const ActionChunk expected = to_absolute(l.chunk, local.mask(), obs.reference);
  EXPECT_LT((r.chunk.leftCols(3) - expected.leftCols(3)).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_GE(remote.last_infer_ms(), 0.0);

  history.back().features["hand_pos"](1) = std::numeric_limits<float>::infinity();
  try {
    (void)remote.decide(history, {}, unused);
    FAIL() << "the server accepted a non-finite state";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("server error: \"observation/state\" has a non-finite"),
              std::string::npos)
        << e.what();
  }
  EXPECT_THROW(RemotePolicy("http://127.0.0.1:1"), ConfigError);
  EXPECT_THROW(RemotePolicy("ws://127.0.0.1:1", 2.0), Error);  // nothing listens on port 1
}

TEST(RemotePolicy, RtcOverTheServerEqualsTheLocalGuidedPolicy) {
  // the client sends its committed plan and delay; the server guides its sampling toward them
  // exactly as the in-process RTC policy does (same seed), and announces the fields
  const Trained& t = trained();
  ServeOptions options;
  options.seed = 4;
  RunningServer server(served(t.run, options));
  RemotePolicy remote(fmt::format("ws://127.0.0.1:{}", server->port()));
  ASSERT_TRUE(remote.supports_rtc());
  RemotePolicy plain_remote(fmt::format("ws://127.0.0.1:{}", server->port()));
  EXPECT_EQ(remote.metadata()["rtc"]["prefix"], wire::kRtcPrefixKey);
  Policy policy = Policy::load(t.run);
  const PolicyObservation obs = window(policy, t.file, 6);
  std::deque<ObservationFrame> history = frames_of(obs);
  ChunkContext context;
  context.planned = ActionChunk::Zero(5, kStateDim);
  for (int i = 0; i < 5; ++i) {
    context.planned.row(i) = obs.reference.vector().transpose();
    context.planned(i, kX) += 0.02 * (i + 1);  // a plan moving along x
  }
  context.delay_steps = 2;
  Rng unused(0), rng(4), plain_rng(4);
  // without enable_rtc() the plan stays on the client (every strategy but RTC)
  const ChunkDecision unsent = plain_remote.decide(history, context, unused);
  remote.enable_rtc();
  const ChunkDecision r = remote.decide(history, context, unused);
  ChunkGuidance guidance;
  guidance.kind = ChunkGuidance::Kind::kRtc;
  LocalPolicy local(policy, std::nullopt, guidance);
  const ActionChunk expected =
      to_absolute(local.decide(history, context, rng).chunk, local.mask(), obs.reference);
  EXPECT_LT((r.chunk.leftCols(3) - expected.leftCols(3)).cwiseAbs().maxCoeff(), 1e-6);
  LocalPolicy unguided(policy, std::nullopt);
  const ActionChunk plain =
      to_absolute(unguided.decide(history, context, plain_rng).chunk, local.mask(), obs.reference);
  EXPECT_GT((plain.leftCols(3) - expected.leftCols(3)).cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_LT((unsent.chunk.leftCols(3) - plain.leftCols(3)).cwiseAbs().maxCoeff(), 1e-6);
  // a delay longer than the plan (a slow reply) is clamped, not refused
  context.delay_steps = 40;
  EXPECT_NO_THROW((void)remote.decide(history, context, unused));
  // the frozen rows are pulled toward the plan
  EXPECT_LT((expected.topRows(2).leftCols(3) - context.planned.topRows(2).leftCols(3)).norm(),
            (plain.topRows(2).leftCols(3) - context.planned.topRows(2).leftCols(3)).norm());
}

TEST(Session, MalformedRtcFieldsNameTheFieldAndAnExecutingServerRefusesThem) {
  const Trained& t = trained();
  const ServedPolicy s(Policy::load(t.run), std::nullopt, {});
  const PolicyObservation obs = window(s.policy(), t.file, 3);
  const auto error = [](const ServedPolicy& served, const wire::Message& m) {
    try {
      Session session(served);
      (void)session.infer(m);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::vector<double> plan(3 * kStateDim, 0.1);
  wire::Message m = message(obs, 2, 7);
  m[wire::kRtcPrefixKey] = wire::NdArray::from_doubles(plan, {3, kStateDim});
  EXPECT_NE(error(s, m).find("RTC needs both"), std::string::npos) << error(s, m);
  m[wire::kRtcDelayKey] = std::int64_t{9};
  EXPECT_NE(error(s, m).find("\"tandem/rtc_delay_steps\" must be an integer in 0..8"),
            std::string::npos)
      << error(s, m);
  m[wire::kRtcDelayKey] = std::int64_t{2};
  EXPECT_EQ(error(s, m), "");  // well-formed: answered
  std::vector<double> nan = plan;
  nan[4] = std::numeric_limits<double>::quiet_NaN();
  m[wire::kRtcPrefixKey] = wire::NdArray::from_doubles(nan, {3, kStateDim});
  EXPECT_NE(error(s, m).find("non-finite"), std::string::npos) << error(s, m);
  // a 1-D array (what a plain msgpack list decodes to) never reads past its values
  m[wire::kRtcPrefixKey] = wire::NdArray::from_doubles(std::vector<double>{0.1, 0.2, 0.3}, {3});
  EXPECT_NE(error(s, m).find("must have shape [P, 8] with 1 <= P <= 8, got [3]"), std::string::npos)
      << error(s, m);
  // the shape is checked before the data is copied
  const wire::DecodeLimits limits = s.decode_limits();
  EXPECT_TRUE(limits.keep_key(wire::kRtcPrefixKey));
  wire::NdArray wide;
  wide.dtype = "<f8";
  wide.shape = {9, kStateDim};  // more rows than T_p = 8
  EXPECT_THROW(limits.check_array(wire::kRtcPrefixKey, wide), ProtocolError);
  // a server that executes (--t-exec) replies with T_a targets, not a chunk to inpaint
  ServeOptions executing;
  executing.t_exec = 4;
  const ServedPolicy e(Policy::load(t.run), std::nullopt, executing);
  EXPECT_FALSE(e.metadata().contains("rtc"));
  m[wire::kRtcPrefixKey] = wire::NdArray::from_doubles(plan, {3, kStateDim});
  EXPECT_NE(error(e, m).find("executes the chunk itself"), std::string::npos) << error(e, m);
}

TEST(RemotePolicy, TandemRolloutRunsTheSimulatorOverAServer) {
  const Trained& t = trained(true);
  RunningServer server(served(t.run));
  const test::CliResult r = test::run_cli(fmt::format(
      "rollout --remote ws://127.0.0.1:{} --task mini-chair --profile train-1 --episodes 1 "
      "--t-exec 4 --time-limit 3",
      server->port()));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("of 1 episodes completed"), std::string::npos) << r.output;
  EXPECT_GT(server->stats().requests, 5U);  // 3 s at 10 Hz, 4 actions a chunk
  const test::CliResult both =
      test::run_cli(fmt::format("rollout --remote ws://127.0.0.1:{} --policy {} --episodes 1",
                                server->port(), t.run.string()));
  EXPECT_EQ(both.exit_code, 1);
  EXPECT_NE(both.output.find("either --policy"), std::string::npos) << both.output;
}

}  // namespace
}  // namespace tandem::serve
