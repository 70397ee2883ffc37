#include <fmt/chrono.h>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <vector>

#include "commands.hpp"
#include "safety_options.hpp"
#include "steering_options.hpp"
#include "tandem/core/error.hpp"
#include "tandem/policy/row_linear.hpp"
#include "tandem/policy/threads.hpp"
#include "tandem/serve/best_of_n_proxy.hpp"
#include "tandem/serve/policy_server.hpp"

namespace tandem::cli {

namespace {

// the network flags `tandem serve` and `tandem proxy` share
struct ServerFlags {
  std::string host = "127.0.0.1";
  int port = 8000;
  double max_frame_mb = 0.0;
  double request_timeout_s = 10.0;
  double idle_timeout_s = 300.0;
  int max_connections = 8;
  int max_queue = 8;
  int inference_threads = 1;
  int io_threads = serve::ServerConfig{}.io_threads;
  double max_staleness_ms = 0.0;
  std::string api_key;
  std::string api_key_file;
};

struct ServeOptionsCli {
  std::string policy;
  SteeringOptions steering;
  int t_exec = 0;
  double speed = 1.0;
  ServerFlags server;
  int max_batch = 4;
  double batch_window_ms = 0.0;
  std::uint64_t seed = 0;
  int threads = 1;
  SafetyOptions safety;
};

struct ProxyOptionsCli {
  serve::ProxyOptions proxy;
  std::string basins;
  bool pull = false;
  std::string upstream_api_key_file;
  ServerFlags server;
};

void log_line(const std::string& line) {
  const auto now = std::chrono::floor<std::chrono::milliseconds>(std::chrono::system_clock::now());
  fmt::print("{:%H:%M:%S} {}\n", now, line);
  std::fflush(stdout);
}

// the first line of a key file (which keeps the key out of `ps`)
std::string read_key_file(const std::string& path, const char* flag) {
  std::ifstream in(path);
  std::string key;
  if (!in || !std::getline(in, key))
    throw ConfigError(fmt::format("{} {}: cannot read a key from it", flag, path));
  if (!key.empty() && key.back() == '\r') key.pop_back();
  if (key.empty()) throw ConfigError(fmt::format("{} {}: the first line is empty", flag, path));
  return key;
}

// the key from --api-key or --api-key-file
std::string api_key(const ServerFlags& o) {
  if (o.api_key_file.empty()) return o.api_key;
  if (!o.api_key.empty()) throw ConfigError("give --api-key or --api-key-file, not both");
  return read_key_file(o.api_key_file, "--api-key-file");
}

void add_server_flags(CLI::App& cmd, ServerFlags& o, const std::string& frame_default) {
  cmd.add_option("--host", o.host, "address to listen on")->capture_default_str();
  cmd.add_option("--port", o.port, "port (0: any free one)")->capture_default_str();
  cmd.add_option("--max-frame-mb", o.max_frame_mb,
                 "largest observation frame accepted (MiB; 0: " + frame_default + ")")
      ->capture_default_str();
  cmd.add_option("--max-connections", o.max_connections,
                 "websocket connections at once (more get HTTP 503)")
      ->capture_default_str();
  cmd.add_option("--max-queue", o.max_queue,
                 "requests waiting for inference (more are answered busy, close 1013)")
      ->capture_default_str();
  cmd.add_option("--inference-threads", o.inference_threads,
                 "requests (or batches) inferred at the same time, one core each")
      ->capture_default_str();
  cmd.add_option("--io-threads", o.io_threads,
                 "threads for network I/O (inference has its own; one serves thousands of "
                 "requests/s)")
      ->capture_default_str();
  cmd.add_option("--max-staleness-ms", o.max_staleness_ms,
                 "refuse observations whose observation/unix_time_s is older (0: off)")
      ->capture_default_str();
  cmd.add_option("--api-key", o.api_key,
                 "require Authorization: Api-Key KEY at the upgrade (visible in ps: prefer "
                 "--api-key-file)");
  cmd.add_option("--api-key-file", o.api_key_file, "read the API key from this file's first line");
  cmd.add_option("--request-timeout-s", o.request_timeout_s,
                 "a frame that started must arrive within this")
      ->capture_default_str();
  cmd.add_option("--idle-timeout-s", o.idle_timeout_s,
                 "close connections that send no request for this long")
      ->capture_default_str();
}

serve::ServerConfig server_config(const ServerFlags& o, const std::string& frame_default) {
  serve::ServerConfig config;
  config.host = o.host;
  if (o.port < 0 || o.port > 65535)
    throw ConfigError(fmt::format("--port {} is not a port", o.port));
  config.port = static_cast<unsigned short>(o.port);
  if (!(o.max_frame_mb >= 0.0) || o.max_frame_mb > 4096.0) {
    throw ConfigError(fmt::format("--max-frame-mb must be 0 ({}) or up to 4096, got {}",
                                  frame_default, o.max_frame_mb));
  }
  config.max_frame_bytes = static_cast<std::size_t>(o.max_frame_mb * 1024 * 1024);
  config.request_timeout_s = o.request_timeout_s;
  config.idle_timeout_s = o.idle_timeout_s;
  config.max_connections = o.max_connections;
  config.max_queue = o.max_queue;
  config.inference_threads = o.inference_threads;
  config.io_threads = o.io_threads;
  config.max_staleness_ms = o.max_staleness_ms;
  config.api_key = api_key(o);
  config.log = log_line;
  return config;
}

// logs the limits in force, serves until SIGINT / SIGTERM, logs the counters
void run_server(serve::PolicyServer& server, const serve::ServerConfig& config) {
  server.stop_on_signals();
  log_line(fmt::format(
      "limits: frames up to {} bytes, {} connections, {} queued requests, batches of up to {}{} "
      "on {} inference thread(s), idle {} s{}{}",
      server.max_frame_bytes(), config.max_connections, config.max_queue, config.max_batch,
      config.max_batch < 2     ? ""
      : row_linear_available() ? " (replies bit for bit as one at a time)"
                               : " (replies as one at a time to float rounding: no AVX2 and FMA)",
      config.inference_threads, config.idle_timeout_s,
      config.max_staleness_ms > 0
          ? fmt::format(", observations at most {} ms old", config.max_staleness_ms)
          : std::string(),
      config.api_key.empty() ? ", no API key" : ", API key required"));
  if (config.api_key.empty() && config.host != "127.0.0.1" && config.host != "::1") {
    log_line(
        fmt::format("warning: listening on {} without --api-key: anyone who reaches this "
                    "port can obtain robot commands",
                    config.host));
  }
  log_line(fmt::format("listening on ws://{}:{} (health: http://{}:{}/healthz)", config.host,
                       server.port(), config.host, server.port()));
  server.run();
  const serve::ServerStats s = server.stats();
  log_line(fmt::format("stopped: {} connections, {} replies, {} errors, {} refused, {} batched",
                       s.connections, s.requests, s.errors, s.refused, s.batched));
}

void serve(const ServeOptionsCli& o) {
  set_compute_threads(o.threads);
  serve::ServeOptions options;
  if (o.t_exec > 0) options.t_exec = o.t_exec;
  options.speed = o.speed;
  options.seed = o.seed;
  options.limits = o.safety.apply();
  auto served = std::make_shared<const serve::ServedPolicy>(Policy::load(o.policy),
                                                            make_steering(o.steering), options);
  serve::ServerConfig config = server_config(o.server, "the policy's observation size");
  config.max_batch = o.max_batch;
  config.batch_window_ms = o.batch_window_ms;
  serve::PolicyServer server(served, config);
  const nlohmann::json m = served->metadata();
  log_line(fmt::format("serving {} ({} policy, step {}): {} actions x {} per reply, {}{}", o.policy,
                       m["policy"]["type"].get<std::string>(), m["policy"]["step"].get<int>(),
                       served->reply_rows(), kStateDim,
                       o.t_exec > 0 ? fmt::format("executor T_a {} speed {}", o.t_exec, o.speed)
                                    : std::string("whole chunks"),
                       o.steering.any()
                           ? fmt::format(", steer {} pull {}", o.steering.steer, o.steering.pull)
                           : std::string()));
  log_line("safety: " + describe(options.limits, 1.0 / m["control_rate_hz"].get<double>()) +
           " (the tracking bound and separation are applied by the robot-side controller)");
  run_server(server, config);
}

void proxy(ProxyOptionsCli o) {
  if (o.basins.empty()) throw ConfigError("--basins basins.json is required (tandem basins)");
  SteeringConfig steering;
  steering.pull = o.pull;
  if (!o.upstream_api_key_file.empty()) {
    if (!o.proxy.upstream_api_key.empty())
      throw ConfigError("give --upstream-api-key or --upstream-api-key-file, not both");
    o.proxy.upstream_api_key = read_key_file(o.upstream_api_key_file, "--upstream-api-key-file");
  }
  const std::string frame_default = fmt::format("{} MiB", o.proxy.frame_bytes >> 20);
  serve::ServerConfig config = server_config(o.server, frame_default);
  config.max_batch = 1;  // the upstream samples; nothing here to batch
  auto endpoint = std::make_shared<const serve::BestOfNProxy>(
      FkSteering(Basins::load(o.basins), steering), o.proxy);
  serve::PolicyServer server(endpoint, config);
  log_line(fmt::format(
      "proxy for {} ({} actions per reply): best of {} by the basin reward of {} basins{}",
      o.proxy.upstream, endpoint->horizon(), o.proxy.samples,
      endpoint->steering().reward().basins().size(), o.pull ? ", with the basin pull" : ""));
  run_server(server, config);
}

}  // namespace

void add_serve_command(CLI::App& app) {
  auto o = std::make_shared<ServeOptionsCli>();
  CLI::App* cmd = app.add_subcommand(
      "serve", "Serve a policy over the openpi websocket protocol (msgpack-numpy)");
  cmd->add_option("--policy", o->policy, "run directory or checkpoint")->required();
  add_steering_options(*cmd, o->steering);
  cmd->add_option("--t-exec", o->t_exec,
                  "execute on the server: replies of T_a aligned targets (0: whole chunks)")
      ->capture_default_str();
  cmd->add_option("--speed", o->speed, "execution rate / training rate (announced to clients)")
      ->capture_default_str();
  add_server_flags(*cmd, o->server, "the policy's observation size");
  cmd->add_option("--max-batch", o->max_batch,
                  "requests sampled together in one forward pass per step (1: one at a time)")
      ->capture_default_str();
  cmd->add_option("--batch-window-ms", o->batch_window_ms,
                  "wait this long after a request for others to batch with (0: no wait)")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "every connection samples from this seed")
      ->capture_default_str();
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  add_safety_options(*cmd, o->safety);
  cmd->callback([o] { serve(*o); });
}

void add_proxy_command(CLI::App& app) {
  auto o = std::make_shared<ProxyOptionsCli>();
  CLI::App* cmd = app.add_subcommand(
      "proxy",
      "Basin steering for a policy served elsewhere: openpi protocol downstream, best of N "
      "upstream replies by the basin reward, optional pull");
  cmd->add_option("--upstream", o->proxy.upstream, "ws://HOST:PORT of an openpi-protocol server")
      ->required();
  cmd->add_option("--basins", o->basins, "basins JSON (tandem basins)")->required();
  cmd->add_option("--samples", o->proxy.samples, "N: upstream requests per observation")
      ->capture_default_str();
  cmd->add_flag("--pull", o->pull, "basin pull on the chosen chunk");
  cmd->add_option("--position-key", o->proxy.position_key,
                  "observation array holding the end-effector position (its last row)")
      ->capture_default_str();
  cmd->add_option("--position-index", o->proxy.position_index,
                  "the position's first entry in that row")
      ->capture_default_str();
  cmd->add_option("--action-position-index", o->proxy.action_position_index,
                  "first of the three columns of the upstream's actions that are absolute "
                  "end-effector positions")
      ->capture_default_str();
  cmd->add_option("--upstream-api-key", o->proxy.upstream_api_key,
                  "API key sent upstream (visible in ps: prefer --upstream-api-key-file)");
  cmd->add_option("--upstream-api-key-file", o->upstream_api_key_file,
                  "read the upstream API key from this file's first line");
  cmd->add_option("--upstream-timeout-s", o->proxy.upstream_timeout_s,
                  "each upstream request must be answered within this")
      ->capture_default_str();
  add_server_flags(*cmd, o->server, "8 MiB");
  cmd->callback([o] { proxy(*o); });
}

}  // namespace tandem::cli
