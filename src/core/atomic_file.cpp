#include "tandem/core/atomic_file.hpp"

#include <fcntl.h>
#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <string>

#include "tandem/core/error.hpp"

namespace tandem {

namespace {
[[noreturn]] void fail(const std::filesystem::path& path, const char* what) {
  throw Error(fmt::format("cannot write {}: {} ({})", path.string(), what, std::strerror(errno)));
}
}  // namespace

void write_file_atomic(const std::filesystem::path& path, std::string_view content) {
  const std::filesystem::path parent = path.parent_path();
  if (!parent.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(parent, ec);
    if (ec) throw Error(fmt::format("cannot create folder {}: {}", parent.string(), ec.message()));
  }
  std::string temp = path.string() + ".tmp.XXXXXX";
  const int fd = ::mkstemp(temp.data());
  if (fd < 0) fail(path, "creating a temporary file failed");
  std::size_t written = 0;
  while (written < content.size()) {
    const ssize_t n = ::write(fd, content.data() + written, content.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      ::unlink(temp.c_str());
      fail(path, "writing failed");
    }
    written += static_cast<std::size_t>(n);
  }
  // mkstemp creates 0600; results are meant to be shared like any other file
  ::fchmod(fd, 0644);
  const bool synced = ::fsync(fd) == 0;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) {
    ::unlink(temp.c_str());
    fail(path, "flushing failed");
  }
  if (::rename(temp.c_str(), path.c_str()) != 0) {
    ::unlink(temp.c_str());
    fail(path, "renaming the temporary file failed");
  }
  // the rename itself is only durable once the folder is
  sync_to_disk(parent.empty() ? std::filesystem::path(".") : parent);
}

void sync_to_disk(const std::filesystem::path& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, "opening it to flush it to disk failed");
  const bool synced = ::fsync(fd) == 0;
  ::close(fd);
  if (!synced) fail(path, "flushing it to disk failed");
}

}  // namespace tandem
