#include "launch.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <vector>

#include "tandem/core/error.hpp"

extern char** environ;

namespace tandem::cli {

namespace {

std::vector<std::string> own_command_line() {
  std::ifstream in("/proc/self/cmdline", std::ios::binary);
  const std::string raw((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::vector<std::string> args;
  std::string current;
  for (const char c : raw) {
    if (c == '\0') {
      args.push_back(current);
      current.clear();
    } else {
      current.push_back(c);
    }
  }
  if (args.empty())
    throw Error("--nproc: cannot read this process's command line (/proc/self/cmdline)");
  return args;
}

// A port nobody listens on now; the kernel's pick for an ephemeral bind.
int free_local_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) throw Error(fmt::format("--nproc: cannot open a socket: {}", std::strerror(errno)));
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  address.sin_port = 0;
  socklen_t length = sizeof(address);
  const bool ok = ::bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  ::close(fd);
  if (!ok) throw Error(fmt::format("--nproc: cannot find a free port: {}", std::strerror(errno)));
  return ntohs(address.sin_port);
}

std::string describe(int status) {
  if (WIFEXITED(status)) return fmt::format("exit status {}", WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return fmt::format("signal {} ({})", WTERMSIG(status), strsignal(WTERMSIG(status)));
  return fmt::format("wait status {}", status);
}

}  // namespace

void launch_local_ranks(int ranks, const std::string& option) {
  std::vector<std::string> args = own_command_line();
  std::vector<std::string> kept;
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == option) {
      ++i;  // its value
    } else if (args[i].rfind(option + "=", 0) != 0) {
      kept.push_back(args[i]);
    }
  }
  const int port = free_local_port();
  std::vector<std::string> inherited;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry(*e);
    const std::string name = entry.substr(0, entry.find('='));
    if (name != "RANK" && name != "LOCAL_RANK" && name != "WORLD_SIZE" && name != "MASTER_ADDR" &&
        name != "MASTER_PORT") {
      inherited.push_back(entry);
    }
  }
  std::vector<char*> argv;
  for (std::string& a : kept) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<pid_t> children;
  const auto stop_all = [&] {
    for (const pid_t child : children)
      if (child > 0) ::kill(child, SIGTERM);
  };
  for (int rank = 0; rank < ranks; ++rank) {
    std::vector<std::string> env = inherited;
    env.push_back(fmt::format("RANK={}", rank));
    env.push_back(fmt::format("LOCAL_RANK={}", rank));
    env.push_back(fmt::format("WORLD_SIZE={}", ranks));
    env.push_back("MASTER_ADDR=127.0.0.1");
    env.push_back(fmt::format("MASTER_PORT={}", port));
    std::vector<char*> envp;
    for (std::string& e : env) envp.push_back(e.data());
    envp.push_back(nullptr);
    pid_t pid = 0;
    const int rc =
        ::posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv.data(), envp.data());
    if (rc != 0) {
      stop_all();
      throw Error(fmt::format("--nproc: cannot start rank {}: {}", rank, std::strerror(rc)));
    }
    children.push_back(pid);
  }
  int first_failed = -1;
  std::string how;
  for (std::size_t left = children.size(); left > 0;) {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    for (std::size_t r = 0; r < children.size(); ++r) {
      if (children[r] != pid) continue;
      children[r] = -1;
      --left;
      if (!(WIFEXITED(status) && WEXITSTATUS(status) == 0) && first_failed < 0) {
        first_failed = static_cast<int>(r);
        how = describe(status);
        stop_all();
      }
    }
  }
  if (first_failed >= 0) {
    throw Error(fmt::format("rank {} of {} failed ({}); the other ranks were stopped", first_failed,
                            ranks, how));
  }
}

}  // namespace tandem::cli
