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
#include "tandem/policy/threads.hpp"
#include "tandem/serve/policy_server.hpp"

namespace tandem::cli {

namespace {

struct ServeOptionsCli {
  std::string policy;
  SteeringOptions steering;
  int t_exec = 0;
  double speed = 1.0;
  std::string host = "127.0.0.1";
  int port = 8000;
  double max_frame_mb = 0.0;
  double request_timeout_s = 10.0;
  double idle_timeout_s = 300.0;
  int max_connections = 8;
  int max_queue = 8;
  int max_batch = 4;
  double batch_window_ms = 0.0;
  double max_staleness_ms = 0.0;
  std::string api_key;
  std::string api_key_file;
  std::uint64_t seed = 0;
  int threads = 1;
  SafetyOptions safety;
};

void log_line(const std::string& line) {
  const auto now = std::chrono::floor<std::chrono::milliseconds>(std::chrono::system_clock::now());
  fmt::print("{:%H:%M:%S} {}\n", now, line);
  std::fflush(stdout);
}

// the key from --api-key or the first line of --api-key-file (which keeps it out of `ps`)
std::string api_key(const ServeOptionsCli& o) {
  if (o.api_key_file.empty()) return o.api_key;
  if (!o.api_key.empty()) throw ConfigError("give --api-key or --api-key-file, not both");
  std::ifstream in(o.api_key_file);
  std::string key;
  if (!in || !std::getline(in, key))
    throw ConfigError(fmt::format("--api-key-file {}: cannot read a key from it", o.api_key_file));
  if (!key.empty() && key.back() == '\r') key.pop_back();
  if (key.empty())
    throw ConfigError(fmt::format("--api-key-file {}: the first line is empty", o.api_key_file));
  return key;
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
  serve::ServerConfig config;
  config.host = o.host;
  if (o.port < 0 || o.port > 65535)
    throw ConfigError(fmt::format("--port {} is not a port", o.port));
  config.port = static_cast<unsigned short>(o.port);
  if (!(o.max_frame_mb >= 0.0) || o.max_frame_mb > 4096.0) {
    throw ConfigError(fmt::format(
        "--max-frame-mb must be 0 (the policy's observation size) or up to 4096, got {}",
        o.max_frame_mb));
  }
  config.max_frame_bytes = static_cast<std::size_t>(o.max_frame_mb * 1024 * 1024);
  config.request_timeout_s = o.request_timeout_s;
  config.idle_timeout_s = o.idle_timeout_s;
  config.max_connections = o.max_connections;
  config.max_queue = o.max_queue;
  config.max_batch = o.max_batch;
  config.batch_window_ms = o.batch_window_ms;
  config.max_staleness_ms = o.max_staleness_ms;
  config.api_key = api_key(o);
  config.log = log_line;
  serve::PolicyServer server(served, config);
  server.stop_on_signals();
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
  log_line(fmt::format(
      "limits: frames up to {} bytes, {} connections, {} queued requests, batches of up to {}, "
      "idle {} s{}{}",
      server.max_frame_bytes(), config.max_connections, config.max_queue, config.max_batch,
      config.idle_timeout_s,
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
  log_line(fmt::format("listening on ws://{}:{} (health: http://{}:{}/healthz)", o.host,
                       server.port(), o.host, server.port()));
  server.run();
  const serve::ServerStats s = server.stats();
  log_line(fmt::format("stopped: {} connections, {} replies, {} errors, {} refused, {} batched",
                       s.connections, s.requests, s.errors, s.refused, s.batched));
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
  cmd->add_option("--host", o->host, "address to listen on")->capture_default_str();
  cmd->add_option("--port", o->port, "port (0: any free one)")->capture_default_str();
  cmd->add_option("--max-frame-mb", o->max_frame_mb,
                  "largest observation frame accepted (MiB; 0: the policy's observation size)")
      ->capture_default_str();
  cmd->add_option("--max-connections", o->max_connections,
                  "websocket connections at once (more get HTTP 503)")
      ->capture_default_str();
  cmd->add_option("--max-queue", o->max_queue,
                  "requests waiting for inference (more are answered busy, close 1013)")
      ->capture_default_str();
  cmd->add_option("--max-batch", o->max_batch,
                  "requests sampled together in one forward pass per step (1: one at a time)")
      ->capture_default_str();
  cmd->add_option("--batch-window-ms", o->batch_window_ms,
                  "wait this long after a request for others to batch with (0: no wait)")
      ->capture_default_str();
  cmd->add_option("--max-staleness-ms", o->max_staleness_ms,
                  "refuse observations whose observation/unix_time_s is older (0: off)")
      ->capture_default_str();
  cmd->add_option("--api-key", o->api_key,
                  "require Authorization: Api-Key KEY at the upgrade (visible in ps: prefer "
                  "--api-key-file)");
  cmd->add_option("--api-key-file", o->api_key_file,
                  "read the API key from this file's first line");
  cmd->add_option("--request-timeout-s", o->request_timeout_s,
                  "a frame that started must arrive within this")
      ->capture_default_str();
  cmd->add_option("--idle-timeout-s", o->idle_timeout_s,
                  "close connections that send no request for this long")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "every connection samples from this seed")
      ->capture_default_str();
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  add_safety_options(*cmd, o->safety);
  cmd->callback([o] { serve(*o); });
}

}  // namespace tandem::cli
