#pragma once
// Several samplers of one policy, each stepping on its own thread (one per served request),
// evaluate their particles in one network call per denoising step: the call waits until every
// sampler still running has asked, then runs the rows of all of them as one batch. Each sampler
// keeps its own observation, particles, RNG and steering; only the forward pass is shared.

#include <condition_variable>
#include <exception>
#include <memory>
#include <mutex>
#include <vector>

#include "tandem/policy/policy.hpp"

namespace tandem {

/// A batch of `seats` samplers:
///
///   ForwardBatch batch(policy, 2);
///   // on thread i: auto sampler = batch.seat(i).bind(observation_i); sample(*sampler, rng_i);
class ForwardBatch {
 public:
  /// One place in a batch, handed to the thread that samples it.
  class Seat {
   public:
    /// No batch: bind() is Policy::bind.
    Seat() = default;
    Seat(Seat&& other) noexcept;
    Seat& operator=(Seat&& other) noexcept;
    Seat(const Seat&) = delete;
    Seat& operator=(const Seat&) = delete;
    /// An unused seat leaves the batch, so that the others stop waiting for it.
    ~Seat();
    /// A sampler for `observation` whose network calls join the batch; the seat goes with it
    /// (destroying the sampler leaves the batch). Without a batch: policy.bind(observation).
    /// Throws what Policy::bind throws, and ConfigError for a policy other than the batch's.
    [[nodiscard]] std::unique_ptr<Sampler> bind(const Policy& policy,
                                                const PolicyObservation& observation);

   private:
    friend class ForwardBatch;
    Seat(ForwardBatch* batch, int index) : batch_(batch), index_(index) {}
    ForwardBatch* batch_ = nullptr;
    int index_ = -1;
  };

  /// A batch of `seats` (>= 1) samplers of `policy`, which must outlive it.
  ForwardBatch(const Policy& policy, int seats);
  ~ForwardBatch();
  ForwardBatch(const ForwardBatch&) = delete;
  ForwardBatch& operator=(const ForwardBatch&) = delete;

  /// Seat `index` (0 <= index < seats), each handed out once.
  [[nodiscard]] Seat seat(int index);
  /// Network calls made so far (one per round in which any sampler asked).
  [[nodiscard]] int calls() const;

 private:
  struct Request;  // a seat's call: its tensors and error (LibTorch's types, in the source)
  at::Tensor forward(int index, const at::Tensor& x, const at::Tensor& t, const at::Tensor& memory);
  void leave();
  void run_locked();

  const Policy& policy_;
  mutable std::mutex mutex_;
  std::condition_variable done_;
  std::vector<Request> requests_;
  std::vector<bool> handed_out_;
  int active_;
  int waiting_ = 0;
  int calls_ = 0;
};

}  // namespace tandem
