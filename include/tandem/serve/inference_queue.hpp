#pragma once
// The server's inference threads: jobs run in arrival order; up to `max_batch` of those waiting
// run together on the worker's thread, each on a fiber of its own, with their network calls
// joined into one forward pass per denoising step (ForwardBatch). With several workers, batches
// run side by side (one core each). A bounded number wait, and a job beyond the bound is refused at
// once (the server answers "busy") instead of growing the queue.

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "tandem/policy/forward_batch.hpp"

namespace tandem::serve {

/// How the queue forms batches.
struct BatchOptions {
  int max_batch = 1;       ///< jobs sampled together (1: one at a time)
  double window_ms = 0.0;  ///< after the first job, wait this long for more (0: take the waiting)
  /// How many clients may send a job now, each with at most one queued or running (the server's
  /// open connections): the window ends once every one of them has its job in. None: the window
  /// always runs out.
  std::function<std::size_t()> senders = nullptr;
  int workers = 1;  ///< batches that run at the same time, each on its own thread
};

/// Worker threads with one bounded queue:
///
///   InferenceQueue queue(8, &policy, {.max_batch = 4});
///   if (!queue.post([](ForwardBatch::Seat seat) { session.infer(message, std::move(seat)); }))
///     reply_busy();
class InferenceQueue {
 public:
  /// A job: binds its sampler through the seat (an empty seat when it runs alone). Jobs catch
  /// their own errors.
  using Job = ForwardBatch::Job;

  /// Starts the workers; at most `capacity` (>= 1) jobs wait besides those running. Batches
  /// share `policy`'s network calls (it must outlive the queue; none: max_batch must be 1).
  /// Throws ConfigError for a capacity, batch or worker option out of range.
  InferenceQueue(std::size_t capacity, const Policy* policy, BatchOptions batching = {});
  /// Runs the jobs already queued, then joins the workers (unless shut_down() ran).
  ~InferenceQueue();
  InferenceQueue(const InferenceQueue&) = delete;
  InferenceQueue& operator=(const InferenceQueue&) = delete;

  /// Queues `job`; false (and `job` is dropped) when `capacity` jobs are already waiting or the
  /// queue was closed.
  [[nodiscard]] bool post(Job job);
  /// Refuses jobs from now on and drops those still waiting (their clients are going away); the
  /// running ones finish.
  void close();
  /// close(), then joins the workers: a server's shutdown, bounded by the jobs running now.
  void shut_down();
  /// Re-reads BatchOptions::senders for a batch window in progress (call when it has dropped,
  /// e.g. a client went away): the window ends now if every sender left has its job in.
  void senders_changed();
  /// Jobs waiting now (not counting those running).
  [[nodiscard]] std::size_t waiting() const;
  /// Jobs that ran in a batch of two or more so far.
  [[nodiscard]] std::uint64_t batched() const;

 private:
  void loop();
  void stop_workers();
  void run(const std::vector<Job>& jobs);
  Job counted(Job job);

  mutable std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<Job> jobs_;
  const std::size_t capacity_;
  const Policy* policy_;
  const BatchOptions batching_;
  std::uint64_t batched_ = 0;
  bool stopping_ = false;
  bool closed_ = false;
  bool gathering_ = false;   // a worker waits out the batch window; the others wait for it
  std::size_t running_ = 0;  // jobs the workers took and have not finished
  std::vector<std::thread> workers_;
};

}  // namespace tandem::serve
