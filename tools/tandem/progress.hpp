#pragma once
// A one-line progress display on stderr for long jobs.

#include <chrono>
#include <string>

namespace tandem::cli {

/// Prints "label  done/total [=====     ] rate/s  ETA" in place, at most a few times a second.
class Progress {
 public:
  Progress(std::string label, int total);
  /// Reports `done` items finished, with an optional note.
  void update(int done, const std::string& note = "");
  /// Changes the number of items (when it is known only once the work started).
  void set_total(int total) { total_ = total; }
  /// Ends the line.
  void finish();

 private:
  std::string label_;
  int total_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_print_;
};

}  // namespace tandem::cli
