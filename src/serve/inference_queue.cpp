#include "tandem/serve/inference_queue.hpp"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

#include "tandem/core/error.hpp"

namespace tandem::serve {

InferenceQueue::InferenceQueue(std::size_t capacity, const Policy* policy, BatchOptions batching)
    : capacity_(capacity), policy_(policy), batching_(batching) {
  if (capacity < 1) throw ConfigError("serve: the inference queue needs a capacity of at least 1");
  if (batching.max_batch < 1 || batching.max_batch > 64) {
    throw ConfigError(
        fmt::format("serve: max_batch must be between 1 and 64, got {}", batching.max_batch));
  }
  if (!policy && batching.max_batch > 1)
    throw ConfigError("serve: batches need the policy whose network calls they share");
  if (!(batching.window_ms >= 0.0) || batching.window_ms > 1000.0) {
    throw ConfigError(fmt::format("serve: batch_window_ms must be between 0 and 1000, got {}",
                                  batching.window_ms));
  }
  if (batching.workers < 1 || batching.workers > 64) {
    throw ConfigError(
        fmt::format("serve: inference_threads must be between 1 and 64, got {}", batching.workers));
  }
  for (int i = 0; i < batching.workers; ++i) workers_.emplace_back([this] { loop(); });
}

InferenceQueue::~InferenceQueue() { stop_workers(); }

void InferenceQueue::close() {
  std::deque<Job> dropped;  // destroyed outside the lock: a job may own its connection
  {
    std::lock_guard lock(mutex_);
    closed_ = true;
    dropped.swap(jobs_);
  }
}

void InferenceQueue::shut_down() {
  close();
  stop_workers();
}

void InferenceQueue::stop_workers() {
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  ready_.notify_all();
  for (std::thread& worker : workers_) {
    if (worker.joinable()) worker.join();
  }
}

bool InferenceQueue::post(Job job) {
  {
    std::lock_guard lock(mutex_);
    if (closed_ || jobs_.size() >= capacity_) return false;
    jobs_.push_back(std::move(job));
  }
  // all: the one that can take the job may not be the first to wake (a worker gathering a
  // batch waits on the same condition)
  ready_.notify_all();
  return true;
}

void InferenceQueue::senders_changed() {
  // under the lock: a worker between reading senders() and starting to wait would miss the
  // notification
  { const std::lock_guard lock(mutex_); }
  ready_.notify_all();
}

std::size_t InferenceQueue::waiting() const {
  std::lock_guard lock(mutex_);
  return jobs_.size();
}

std::uint64_t InferenceQueue::batched() const {
  std::lock_guard lock(mutex_);
  return batched_;
}

void InferenceQueue::loop() {
  const auto max = static_cast<std::size_t>(batching_.max_batch);
  for (;;) {
    std::vector<Job> jobs;
    {
      std::unique_lock lock(mutex_);
      ready_.wait(lock, [this] { return stopping_ || (!jobs_.empty() && !gathering_); });
      if (jobs_.empty()) return;
      if (max > 1 && batching_.window_ms > 0.0 && !stopping_) {
        gathering_ = true;
        // no point waiting once every client that could send has its job queued or running
        ready_.wait_for(lock, std::chrono::duration<double, std::milli>(batching_.window_ms), [&] {
          return stopping_ || jobs_.size() >= max ||
                 (batching_.senders && jobs_.size() + running_ >= batching_.senders());
        });
        gathering_ = false;
      }
      while (!jobs_.empty() && jobs.size() < max) {
        jobs.push_back(counted(std::move(jobs_.front())));
        jobs_.pop_front();
      }
      if (jobs.size() > 1) batched_ += jobs.size();
      running_ += jobs.size();
    }
    ready_.notify_all();  // what is left, or the end of the window, is another worker's
    run(jobs);
  }
}

InferenceQueue::Job InferenceQueue::counted(Job job) {
  // a job stops counting as running once it returns (it has sent its reply): its client may send
  // again before the rest of the batch is done
  return [this, job = std::move(job)](ForwardBatch::Seat seat) {
    struct Finished {
      InferenceQueue& queue;
      ~Finished() {
        std::lock_guard lock(queue.mutex_);
        --queue.running_;
      }
    } finished{*this};
    job(std::move(seat));
  };
}

void InferenceQueue::run(const std::vector<Job>& jobs) {
  try {
    if (jobs.size() == 1) {
      jobs[0](ForwardBatch::Seat());
    } else {
      ForwardBatch(*policy_).run(jobs);
    }
  } catch (...) {  // jobs report their own errors; nothing may end the worker
  }
}

}  // namespace tandem::serve
