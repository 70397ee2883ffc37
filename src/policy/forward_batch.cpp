#include "tandem/policy/forward_batch.hpp"

#include <fmt/format.h>
#include <sys/mman.h>
#include <torch/torch.h>
#include <ucontext.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>

#include "tandem/core/error.hpp"

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/common_interface_defs.h>
#endif

namespace tandem {

namespace {

constexpr std::size_t kStackBytes = std::size_t{8} << 20;
// makecontext passes a fiber's address as two 32-bit halves
static_assert(sizeof(std::uintptr_t) == 8, "ForwardBatch's fibers assume 64-bit pointers");

// The stack a fiber runs on: mapped, not allocated (pages cost memory once touched), with an
// inaccessible page below it so that an overflow faults instead of writing over other memory.
class FiberStack {
 public:
  FiberStack() : guard_(static_cast<std::size_t>(sysconf(_SC_PAGESIZE))) {
    base_ = mmap(nullptr, guard_ + kStackBytes, PROT_READ | PROT_WRITE,
                 MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE | MAP_STACK, -1, 0);
    if (base_ == MAP_FAILED) {
      throw Error(fmt::format("forward batch: cannot map a {} MiB stack for a job: {}",
                              kStackBytes >> 20, std::strerror(errno)));
    }
    if (mprotect(base_, guard_, PROT_NONE) != 0) {
      munmap(base_, guard_ + kStackBytes);
      throw Error(
          fmt::format("forward batch: cannot protect a job's stack: {}", std::strerror(errno)));
    }
  }
  ~FiberStack() { munmap(base_, guard_ + kStackBytes); }
  FiberStack(const FiberStack&) = delete;
  FiberStack& operator=(const FiberStack&) = delete;

  [[nodiscard]] void* bottom() const { return static_cast<char*>(base_) + guard_; }

 private:
  std::size_t guard_;
  void* base_ = nullptr;
};

// getcontext fills a context that makecontext then points at a fiber's function; it is never
// resumed itself. Kept out of the caller's loop: GCC warns that a function which may return twice
// could clobber the loop's variables (-Wclobbered).
[[gnu::noinline]] void initialise_context(ucontext_t& context) {
  if (getcontext(&context) != 0)
    throw Error(fmt::format("forward batch: getcontext failed: {}", std::strerror(errno)));
}

// AddressSanitizer follows the switches between stacks (the fiber annotations of its interface)
void before_switch([[maybe_unused]] void** fake_stack, [[maybe_unused]] const void* bottom,
                   [[maybe_unused]] std::size_t size) {
#if defined(__SANITIZE_ADDRESS__)
  __sanitizer_start_switch_fiber(fake_stack, bottom, size);
#endif
}

void after_switch([[maybe_unused]] void* fake_stack, [[maybe_unused]] const void** from_bottom,
                  [[maybe_unused]] std::size_t* from_size) {
#if defined(__SANITIZE_ADDRESS__)
  __sanitizer_finish_switch_fiber(fake_stack, from_bottom, from_size);
#endif
}

// Stacks of finished jobs, kept for the next batch on this thread: a fresh mapping would fault
// in its pages again on every run.
class StackPool {
 public:
  std::unique_ptr<FiberStack> take() {
    if (spare_.empty()) return std::make_unique<FiberStack>();
    std::unique_ptr<FiberStack> stack = std::move(spare_.back());
    spare_.pop_back();
    return stack;
  }
  void give_back(std::unique_ptr<FiberStack> stack) { spare_.push_back(std::move(stack)); }

 private:
  std::vector<std::unique_ptr<FiberStack>> spare_;
};

thread_local StackPool stack_pool;

}  // namespace

struct ForwardBatch::Scheduler {
  ucontext_t context{};
  const void* stack_bottom = nullptr;  // the calling thread's stack, for AddressSanitizer
  std::size_t stack_size = 0;
};

struct ForwardBatch::Fiber {
  enum class State { kRunnable, kWaiting, kDone };
  ForwardBatch* batch = nullptr;
  const Job* job = nullptr;
  int index = 0;
  std::unique_ptr<FiberStack> stack = stack_pool.take();
  ucontext_t context{};
  State state = State::kRunnable;
  at::Tensor x, t, memory, out;  // the network call waiting, then its rows of the output
  std::exception_ptr error;      // the forward pass's, thrown in the waiting call
  std::exception_ptr escaped;    // what left the job
};

thread_local ForwardBatch::Fiber* ForwardBatch::current_fiber_ = nullptr;

std::unique_ptr<Sampler> ForwardBatch::Seat::bind(const Policy& policy,
                                                  const PolicyObservation& observation) const {
  if (!batch_) return policy.bind(observation);
  if (&policy != &batch_->policy_)
    throw ConfigError("forward batch: a seat binds the batch's own policy only");
  return policy.bind(
      observation, [batch = batch_, index = index_](const torch::Tensor& x, const torch::Tensor& t,
                                                    const torch::Tensor& memory) {
        return batch->forward(index, x, t, memory);
      });
}

ForwardBatch::ForwardBatch(const Policy& policy)
    : policy_(policy), scheduler_(std::make_unique<Scheduler>()) {}

ForwardBatch::~ForwardBatch() = default;

void ForwardBatch::start(unsigned high, unsigned low) {
  auto* fiber = reinterpret_cast<Fiber*>((static_cast<std::uintptr_t>(high) << 32U) |
                                         static_cast<std::uintptr_t>(low));
  Scheduler& scheduler = *fiber->batch->scheduler_;
  after_switch(nullptr, &scheduler.stack_bottom, &scheduler.stack_size);
  try {
    (*fiber->job)(Seat(fiber->batch, fiber->index));
  } catch (...) {
    fiber->escaped = std::current_exception();
  }
  fiber->state = Fiber::State::kDone;
  before_switch(nullptr, scheduler.stack_bottom, scheduler.stack_size);  // this stack ends
  // returning resumes the scheduler (uc_link)
}

void ForwardBatch::resume(Fiber& fiber) {
  current_fiber_ = &fiber;
  void* fake_stack = nullptr;
  before_switch(&fake_stack, fiber.stack->bottom(), kStackBytes);
  swapcontext(&scheduler_->context, &fiber.context);
  after_switch(fake_stack, nullptr, nullptr);
  current_fiber_ = nullptr;
}

void ForwardBatch::suspend(Fiber& fiber) {
  const Scheduler& scheduler = *fiber.batch->scheduler_;
  void* fake_stack = nullptr;
  before_switch(&fake_stack, scheduler.stack_bottom, scheduler.stack_size);
  swapcontext(&fiber.context, &fiber.batch->scheduler_->context);
  after_switch(fake_stack, nullptr, nullptr);
}

void ForwardBatch::run(const std::vector<Job>& jobs) {
  if (current_fiber_) throw ConfigError("forward batch: a job cannot run a batch of its own");
  // the jobs share this thread's LibTorch state: their own inference guards nest in this one
  const torch::InferenceMode guard;
  std::exception_ptr escaped;
  std::vector<std::unique_ptr<Fiber>> fibers;
  try {
    fibers = make_fibers(jobs);
  } catch (...) {
    // no fiber (a stack that could not be mapped): the jobs still run, one at a time
    for (const Job& job : jobs) {
      try {
        job(Seat());
      } catch (...) {
        if (!escaped) escaped = std::current_exception();
      }
    }
    if (escaped) std::rethrow_exception(escaped);
    return;
  }
  for (;;) {
    // every runnable job runs until it waits for the network or returns
    for (const auto& fiber : fibers) {
      if (fiber->state == Fiber::State::kRunnable) resume(*fiber);
    }
    std::vector<Fiber*> waiting;
    for (const auto& fiber : fibers) {
      if (fiber->state == Fiber::State::kWaiting) waiting.push_back(fiber.get());
    }
    if (waiting.empty()) break;
    forward_waiting(waiting);
  }
  for (const auto& fiber : fibers) {
    if (!escaped) escaped = fiber->escaped;
    stack_pool.give_back(std::move(fiber->stack));
  }
  if (escaped) std::rethrow_exception(escaped);
}

std::vector<std::unique_ptr<ForwardBatch::Fiber>> ForwardBatch::make_fibers(
    const std::vector<Job>& jobs) {
  std::vector<std::unique_ptr<Fiber>> fibers;
  for (std::size_t i = 0; i < jobs.size(); ++i) {
    auto fiber = std::make_unique<Fiber>();
    fiber->batch = this;
    fiber->job = &jobs[i];
    fiber->index = static_cast<int>(i);
    initialise_context(fiber->context);
    fiber->context.uc_stack.ss_sp = fiber->stack->bottom();
    fiber->context.uc_stack.ss_size = kStackBytes;
    fiber->context.uc_link = &scheduler_->context;
    const auto address = reinterpret_cast<std::uintptr_t>(fiber.get());
    makecontext(&fiber->context, reinterpret_cast<void (*)()>(&ForwardBatch::start), 2,
                static_cast<unsigned>(address >> 32U),
                static_cast<unsigned>(address & 0xffffffffU));
    fibers.push_back(std::move(fiber));
  }
  return fibers;
}

torch::Tensor ForwardBatch::forward(int index, const torch::Tensor& x, const torch::Tensor& t,
                                    const torch::Tensor& memory) {
  Fiber* fiber = current_fiber_;
  if (!fiber || fiber->batch != this || fiber->index != index) {
    throw ConfigError(
        "forward batch: a seat's sampler samples inside its own job only (ForwardBatch::run)");
  }
  fiber->x = x;
  fiber->t = t;
  fiber->memory = memory;
  fiber->error = nullptr;
  fiber->state = Fiber::State::kWaiting;
  suspend(*fiber);
  if (fiber->error) std::rethrow_exception(fiber->error);
  return std::move(fiber->out);
}

void ForwardBatch::forward_waiting(const std::vector<Fiber*>& waiting) {
  // whatever fails here is every waiting job's error: nothing may leave the scheduler while jobs
  // are suspended
  try {
    std::vector<torch::Tensor> xs, ts, memories;
    for (const Fiber* f : waiting) {
      xs.push_back(f->x);
      ts.push_back(f->t);
      memories.push_back(
          f->memory.size(0) == f->x.size(0) ? f->memory : f->memory.expand({f->x.size(0), -1, -1}));
    }
    // one product per weight for all rows: the network's products are row_linear's, so each job's
    // rows come out as they would alone
    const torch::Tensor out =
        waiting.size() == 1 ? policy_.forward(xs[0], ts[0], waiting[0]->memory)
                            : policy_.forward(torch::cat(xs), torch::cat(ts), torch::cat(memories));
    std::int64_t row = 0;
    for (Fiber* f : waiting) {
      const std::int64_t m = f->x.size(0);
      f->out = out.narrow(0, row, m);
      row += m;
    }
  } catch (...) {
    for (Fiber* f : waiting) f->error = std::current_exception();
  }
  ++calls_;
  for (Fiber* f : waiting) {
    f->x = f->t = f->memory = torch::Tensor();
    f->state = Fiber::State::kRunnable;
  }
}

}  // namespace tandem
