#include "progress.hpp"

#include <fmt/format.h>
#include <unistd.h>

#include <cstdio>

namespace tandem::cli {

Progress::Progress(std::string label, int total)
    : label_(std::move(label)), total_(total), start_(std::chrono::steady_clock::now()) {}

void Progress::update(int done, const std::string& note) {
  const auto now = std::chrono::steady_clock::now();
  if (done < total_ && now - last_print_ < std::chrono::milliseconds(250)) return;
  last_print_ = now;
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double rate = elapsed > 0 ? done / elapsed : 0.0;
  const double eta = rate > 0 ? (total_ - done) / rate : 0.0;
  constexpr int kWidth = 24;
  const int filled = total_ > 0 ? kWidth * done / total_ : kWidth;
  const std::string bar = std::string(static_cast<std::size_t>(filled), '=') +
                          std::string(static_cast<std::size_t>(kWidth - filled), ' ');
  // a terminal gets one line updated in place, a log one line per update
  const char* end = isatty(STDERR_FILENO) ? "\r" : "\n";
  std::fputs(fmt::format("{} {}/{} [{}] {:.2f}/s ETA {:.0f}s {}{}", label_, done, total_, bar, rate,
                         eta, note, end)
                 .c_str(),
             stderr);
}

void Progress::finish() {
  if (isatty(STDERR_FILENO)) std::fputs("\n", stderr);
}

}  // namespace tandem::cli
