#pragma once
// Thread hand-offs of the daemon (STYLE.md "Thread hand-offs"):
//  - IndexQueue: a bounded single-producer single-consumer ring of indices into a preallocated pool that,
//    when full, drops the OLDEST entry, never the newest. Frames (capture -> GPU) and GPU products
//    (GPU -> matcher) travel through it; nothing is copied or allocated per item.
//  - Latest<T>: a latest-value mailbox (triple buffer). The writer never waits; the reader never waits
//    and gets the newest complete value with its generation (matcher -> motor, motor -> pipeline).
//  - Waker: an eventfd a producer rings after publishing, so a consumer can sleep in poll() together
//    with other descriptors (the motor thread waits on its serial port and its command waker at once).
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace mrnav::pipeline {

// Contract: exactly one producer thread calls acquire()/publish(), exactly one consumer thread calls
// pop()/release(). Pool indices are 0..pool_size()-1 with pool_size() = capacity + 2, so the producer
// always has a slot to fill (one being filled, one held by the consumer, `capacity` queued). Lock-free.
class IndexQueue {
 public:
  explicit IndexQueue(size_t capacity);
  IndexQueue(const IndexQueue&) = delete;
  IndexQueue& operator=(const IndexQueue&) = delete;

  size_t capacity() const { return capacity_; }
  size_t pool_size() const { return capacity_ + 2; }

  // Producer: a pool index to fill. Never fails; when nothing is free it takes the oldest queued entry
  // (counted as dropped).
  uint32_t acquire();
  // Producer: queues a filled index; when the queue is full the oldest queued entry is dropped.
  void publish(uint32_t index);

  // Consumer: the oldest queued index, if any. The consumer must release() the index it took before
  // (or at once after) its next pop.
  std::optional<uint32_t> pop();
  void release(uint32_t index);

  uint64_t published() const { return published_.load(std::memory_order_relaxed); }
  uint64_t dropped() const { return dropped_.load(std::memory_order_relaxed); }

 private:
  bool steal_oldest(uint32_t& index);

  size_t capacity_;
  // Queue of filled indices: head_ written by the producer only; tail_ advanced by the consumer (pop) and
  // by the producer (dropping the oldest), both by compare-exchange. Counters only grow, so no ABA.
  std::vector<std::atomic<uint32_t>> queue_;
  alignas(64) std::atomic<uint64_t> head_{0};
  alignas(64) std::atomic<uint64_t> tail_{0};
  // Free indices going back from the consumer to the producer (plain SPSC ring, never overflows).
  std::vector<std::atomic<uint32_t>> free_;
  alignas(64) std::atomic<uint64_t> free_head_{0};  // consumer writes
  alignas(64) std::atomic<uint64_t> free_tail_{0};  // producer reads
  std::optional<uint32_t> spare_;                   // producer only: an index it took back while publishing
  std::atomic<uint64_t> published_{0};
  std::atomic<uint64_t> dropped_{0};
};

// Latest-value mailbox: one writer, one reader, any trivially copyable or copy-assignable T.
// write() and read() are wait-free; read() returns the newest value written before it.
template <class T>
class Latest {
 public:
  // Writer thread only.
  void write(const T& value) {
    Slot& s = slots_[write_index_];
    s.value = value;
    s.generation = ++generation_;
    const uint32_t previous = middle_.exchange(write_index_ | kFresh, std::memory_order_acq_rel);
    write_index_ = previous & kIndexMask;
  }
  // Reader thread only. Copies the newest value into `out` when one was ever written; returns its
  // generation (0: nothing yet). Equal generations on successive reads mean nothing new arrived.
  uint64_t read(T& out) {
    if (middle_.load(std::memory_order_acquire) & kFresh) {
      const uint32_t previous = middle_.exchange(read_index_, std::memory_order_acq_rel);
      read_index_ = previous & kIndexMask;
    }
    const Slot& s = slots_[read_index_];
    if (s.generation != 0) out = s.value;
    return s.generation;
  }

 private:
  static constexpr uint32_t kFresh = 4;
  static constexpr uint32_t kIndexMask = 3;
  struct Slot {
    T value{};
    uint64_t generation = 0;
  };
  Slot slots_[3];
  alignas(64) std::atomic<uint32_t> middle_{1};
  uint32_t write_index_ = 0;  // writer's own
  uint32_t read_index_ = 2;   // reader's own
  uint64_t generation_ = 0;   // writer's own
};

// eventfd wrapper. notify() from any thread; wait() on one.
class Waker {
 public:
  Waker();
  ~Waker();
  Waker(const Waker&) = delete;
  Waker& operator=(const Waker&) = delete;
  void notify();
  // Waits up to timeout_ms for a notify; true when one came. Clears it.
  bool wait(int timeout_ms);
  // Clears a pending notify without waiting (after polling fd() yourself).
  void clear();
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
};

}  // namespace mrnav::pipeline
