#include "tandem/policy/forward_batch.hpp"

#include <fmt/format.h>
#include <torch/torch.h>

#include "tandem/core/error.hpp"

namespace tandem {

struct ForwardBatch::Request {
  torch::Tensor x, t, memory, out;
  std::exception_ptr error;
  bool waiting = false;
};

ForwardBatch::Seat::Seat(Seat&& other) noexcept : batch_(other.batch_), index_(other.index_) {
  other.batch_ = nullptr;
}

ForwardBatch::Seat& ForwardBatch::Seat::operator=(Seat&& other) noexcept {
  if (this != &other) {
    if (batch_) batch_->leave();
    batch_ = other.batch_;
    index_ = other.index_;
    other.batch_ = nullptr;
  }
  return *this;
}

ForwardBatch::Seat::~Seat() {
  if (batch_) batch_->leave();
}

std::unique_ptr<Sampler> ForwardBatch::Seat::bind(const Policy& policy,
                                                  const PolicyObservation& observation) {
  if (!batch_) return policy.bind(observation);
  if (&policy != &batch_->policy_)
    throw ConfigError("forward batch: a seat binds the batch's own policy only");
  // the sampler's network calls hold the seat: when the sampler goes, the seat leaves
  struct Member {
    Member(ForwardBatch* b, int i) : batch(b), index(i) {}
    Member(const Member&) = delete;
    Member& operator=(const Member&) = delete;
    ~Member() { batch->leave(); }
    ForwardBatch* batch;
    int index;
  };
  auto member = std::make_shared<Member>(batch_, index_);
  batch_ = nullptr;
  // should bind throw, `member` leaves the batch as it goes out of scope
  return policy.bind(observation, [member](const torch::Tensor& x, const torch::Tensor& t,
                                           const torch::Tensor& memory) {
    return member->batch->forward(member->index, x, t, memory);
  });
}

ForwardBatch::ForwardBatch(const Policy& policy, int seats)
    : policy_(policy),
      requests_(static_cast<std::size_t>(std::max(seats, 0))),
      handed_out_(requests_.size(), false),
      active_(seats) {
  if (seats < 1) throw ConfigError(fmt::format("forward batch: seats must be >= 1, got {}", seats));
}

ForwardBatch::Seat ForwardBatch::seat(int index) {
  std::lock_guard lock(mutex_);
  if (index < 0 || index >= static_cast<int>(requests_.size()) || handed_out_[index]) {
    throw ConfigError(
        fmt::format("forward batch: seat {} of {} is not free", index, requests_.size()));
  }
  handed_out_[index] = true;
  return {this, index};
}

int ForwardBatch::calls() const {
  std::lock_guard lock(mutex_);
  return calls_;
}

ForwardBatch::~ForwardBatch() = default;

torch::Tensor ForwardBatch::forward(int index, const torch::Tensor& x, const torch::Tensor& t,
                                    const torch::Tensor& memory) {
  std::unique_lock lock(mutex_);
  Request& r = requests_[static_cast<std::size_t>(index)];
  r.x = x;
  r.t = t;
  r.memory = memory;
  r.error = nullptr;
  r.waiting = true;
  ++waiting_;
  if (waiting_ == active_) {
    run_locked();
  } else {
    done_.wait(lock, [&r] { return !r.waiting; });
  }
  if (r.error) std::rethrow_exception(r.error);
  return std::move(r.out);
}

void ForwardBatch::leave() {
  std::lock_guard lock(mutex_);
  --active_;
  // the others may have been waiting for this one only
  if (waiting_ > 0 && waiting_ == active_) run_locked();
}

void ForwardBatch::run_locked() {
  std::vector<Request*> batch;
  std::vector<torch::Tensor> xs, ts, memories;
  for (Request& r : requests_) {
    if (!r.waiting) continue;
    batch.push_back(&r);
    xs.push_back(r.x);
    ts.push_back(r.t);
    // each row conditioned on its own observation, as Policy::forward expands one memory
    memories.push_back(r.memory.size(0) == r.x.size(0) ? r.memory
                                                       : r.memory.expand({r.x.size(0), -1, -1}));
  }
  try {
    const torch::InferenceMode guard;
    const torch::Tensor out =
        batch.size() == 1 ? policy_.forward(xs[0], ts[0], batch[0]->memory)
                          : policy_.forward(torch::cat(xs), torch::cat(ts), torch::cat(memories));
    std::int64_t row = 0;
    for (Request* r : batch) {
      const std::int64_t m = r->x.size(0);
      r->out = out.narrow(0, row, m);
      row += m;
    }
  } catch (...) {
    for (Request* r : batch) r->error = std::current_exception();
  }
  ++calls_;
  for (Request* r : batch) {
    r->waiting = false;
    r->x = r->t = r->memory = torch::Tensor();
  }
  waiting_ = 0;
  done_.notify_all();
}

}  // namespace tandem
