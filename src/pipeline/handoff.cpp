#include "mrnav/pipeline/handoff.hpp"

#include <poll.h>
#include <sys/eventfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <fmt/core.h>

#include "mrnav/core/error.hpp"

namespace mrnav::pipeline {

IndexQueue::IndexQueue(size_t capacity)
    : capacity_(std::max<size_t>(1, capacity)), queue_(capacity_), free_(capacity_ + 2) {
  for (size_t i = 0; i < free_.size(); ++i) free_[i].store(static_cast<uint32_t>(i), std::memory_order_relaxed);
  free_head_.store(free_.size(), std::memory_order_release);
}

bool IndexQueue::steal_oldest(uint32_t& index) {
  uint64_t t = tail_.load(std::memory_order_acquire);
  if (t == head_.load(std::memory_order_relaxed)) return false;
  index = queue_[t % capacity_].load(std::memory_order_relaxed);
  return tail_.compare_exchange_strong(t, t + 1, std::memory_order_acq_rel);
}

uint32_t IndexQueue::acquire() {
  if (spare_) {
    const uint32_t i = *spare_;
    spare_.reset();
    return i;
  }
  for (;;) {
    const uint64_t t = free_tail_.load(std::memory_order_relaxed);
    if (t != free_head_.load(std::memory_order_acquire)) {
      const uint32_t i = free_[t % free_.size()].load(std::memory_order_relaxed);
      free_tail_.store(t + 1, std::memory_order_release);
      return i;
    }
    // Nothing free: the consumer holds one and the queue is full, so take the oldest queued entry. A
    // failed steal means the consumer just popped, and its release will follow.
    uint32_t i = 0;
    if (steal_oldest(i)) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      return i;
    }
  }
}

void IndexQueue::publish(uint32_t index) {
  const uint64_t h = head_.load(std::memory_order_relaxed);
  if (h - tail_.load(std::memory_order_acquire) >= capacity_) {
    uint32_t old = 0;
    if (steal_oldest(old)) {
      dropped_.fetch_add(1, std::memory_order_relaxed);
      spare_ = old;  // the next acquire() refills it
    }
  }
  queue_[h % capacity_].store(index, std::memory_order_relaxed);
  head_.store(h + 1, std::memory_order_release);
  published_.fetch_add(1, std::memory_order_relaxed);
}

std::optional<uint32_t> IndexQueue::pop() {
  uint64_t t = tail_.load(std::memory_order_acquire);
  for (;;) {
    if (t == head_.load(std::memory_order_acquire)) return std::nullopt;
    const uint32_t i = queue_[t % capacity_].load(std::memory_order_relaxed);
    if (tail_.compare_exchange_weak(t, t + 1, std::memory_order_acq_rel)) return i;
  }
}

void IndexQueue::release(uint32_t index) {
  const uint64_t h = free_head_.load(std::memory_order_relaxed);
  free_[h % free_.size()].store(index, std::memory_order_relaxed);
  free_head_.store(h + 1, std::memory_order_release);
}

Waker::Waker() : fd_(::eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC)) {
  if (fd_ < 0) throw Error(fmt::format("eventfd: {}", std::strerror(errno)));
}

Waker::~Waker() { ::close(fd_); }

void Waker::notify() {
  const uint64_t one = 1;
  [[maybe_unused]] const ssize_t n = ::write(fd_, &one, sizeof one);
}

void Waker::clear() {
  uint64_t v = 0;
  [[maybe_unused]] const ssize_t n = ::read(fd_, &v, sizeof v);
}

bool Waker::wait(int timeout_ms) {
  pollfd p{fd_, POLLIN, 0};
  int r;
  do {
    r = ::poll(&p, 1, timeout_ms);
  } while (r < 0 && errno == EINTR);
  if (r <= 0) return false;
  clear();
  return true;
}

}  // namespace mrnav::pipeline
