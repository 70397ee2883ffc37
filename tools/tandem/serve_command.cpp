#include <fmt/chrono.h>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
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
  double max_frame_mb = 64.0;
  double request_timeout_s = 10.0;
  double idle_timeout_s = 300.0;
  std::uint64_t seed = 0;
  int threads = 1;
  SafetyOptions safety;
};

void log_line(const std::string& line) {
  const auto now = std::chrono::floor<std::chrono::milliseconds>(std::chrono::system_clock::now());
  fmt::print("{:%H:%M:%S} {}\n", now, line);
  std::fflush(stdout);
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
  if (!(o.max_frame_mb > 0.0))
    throw ConfigError(fmt::format("--max-frame-mb must be positive, got {}", o.max_frame_mb));
  config.max_frame_bytes = static_cast<std::size_t>(o.max_frame_mb * 1024 * 1024);
  config.request_timeout_s = o.request_timeout_s;
  config.idle_timeout_s = o.idle_timeout_s;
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
  log_line(fmt::format("listening on ws://{}:{} (health: http://{}:{}/healthz)", o.host,
                       server.port(), o.host, server.port()));
  server.run();
  const serve::ServerStats s = server.stats();
  log_line(fmt::format("stopped: {} connections, {} replies, {} errors", s.connections, s.requests,
                       s.errors));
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
  cmd->add_option("--max-frame-mb", o->max_frame_mb, "largest observation frame accepted (MiB)")
      ->capture_default_str();
  cmd->add_option("--request-timeout-s", o->request_timeout_s,
                  "a frame that started must arrive within this")
      ->capture_default_str();
  cmd->add_option("--idle-timeout-s", o->idle_timeout_s, "close connections silent this long")
      ->capture_default_str();
  cmd->add_option("--seed", o->seed, "every connection samples from this seed")
      ->capture_default_str();
  cmd->add_option("--threads", o->threads, "torch intra-op threads")->capture_default_str();
  add_safety_options(*cmd, o->safety);
  cmd->callback([o] { serve(*o); });
}

}  // namespace tandem::cli
