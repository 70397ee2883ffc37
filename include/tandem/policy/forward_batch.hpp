#pragma once
// Several samplers of one policy (one per served request) evaluate their particles in one network
// call per denoising step. Each job runs on a fiber of its own, a stack switched on the calling
// thread: when every unfinished job waits for the network, the rows of all of them go through it
// as one batch and each job resumes with its own rows. Each keeps its own observation, particles,
// RNG and steering; only the forward pass is shared, and no thread is made or woken for it.

#include <exception>
#include <functional>
#include <memory>
#include <vector>

#include "tandem/policy/policy.hpp"

namespace tandem {

/// Jobs of one policy sampled together:
///
///   ForwardBatch batch(policy);
///   std::vector<ForwardBatch::Job> jobs = {
///       [&](ForwardBatch::Seat seat) { chunk_a = sample_base(*seat.bind(policy, obs_a), rng_a); },
///       [&](ForwardBatch::Seat seat) { chunk_b = sample_base(*seat.bind(policy, obs_b), rng_b);
///       }};
///   batch.run(jobs);
class ForwardBatch {
 public:
  /// A job's place in the batch.
  class Seat {
   public:
    /// No batch: bind() is Policy::bind.
    Seat() = default;
    /// A sampler for `observation` whose network calls join the batch; it works inside its job
    /// only (elsewhere its calls throw ConfigError). Without a batch: policy.bind(observation).
    /// Throws what Policy::bind throws, and ConfigError for a policy other than the batch's.
    [[nodiscard]] std::unique_ptr<Sampler> bind(const Policy& policy,
                                                const PolicyObservation& observation) const;

   private:
    friend class ForwardBatch;
    Seat(ForwardBatch* batch, int index) : batch_(batch), index_(index) {}
    ForwardBatch* batch_ = nullptr;
    int index_ = -1;
  };
  /// One job: samples through its seat; runs on a fiber of 8 MiB of stack (a thread's default).
  using Job = std::function<void(Seat)>;

  /// A batch of `policy`'s samplers (the policy must outlive it).
  explicit ForwardBatch(const Policy& policy);
  ~ForwardBatch();
  ForwardBatch(const ForwardBatch&) = delete;
  ForwardBatch& operator=(const ForwardBatch&) = delete;

  /// Runs `jobs` together on this thread until every one has returned; then rethrows the first
  /// exception that left a job, if any. When a fiber cannot be made (its stack not mapped), the
  /// jobs run one at a time instead. Throws ConfigError when called from inside a job.
  ///
  /// Jobs share the thread: while a job calls its sampler (where it may be suspended) it must
  /// not hold a lock another job may take, nor be handling an exception (in a catch block, or a
  /// destructor during unwinding: the thread keeps one record of those); every job runs under
  /// c10::InferenceMode (no autograd).
  void run(const std::vector<Job>& jobs);
  /// Network calls made so far (one per round in which any job asked).
  [[nodiscard]] int calls() const { return calls_; }

 private:
  struct Fiber;
  static thread_local Fiber* current_fiber_;  ///< the job running on this thread (none: nullptr)
  static void start(unsigned high, unsigned low);
  [[nodiscard]] std::vector<std::unique_ptr<Fiber>> make_fibers(const std::vector<Job>& jobs);
  void resume(Fiber& fiber);
  static void suspend(Fiber& fiber);
  at::Tensor forward(int index, const at::Tensor& x, const at::Tensor& t, const at::Tensor& memory);
  void forward_waiting(const std::vector<Fiber*>& waiting);

  const Policy& policy_;
  struct Scheduler;  ///< the calling thread's context while jobs run
  std::unique_ptr<Scheduler> scheduler_;
  int calls_ = 0;
};

}  // namespace tandem
