// Hand-offs: the drop-oldest index queue and the latest-value mailbox, alone and under two threads.
#include <thread>

#include <gtest/gtest.h>

#include "mrnav/pipeline/handoff.hpp"

using namespace mrnav::pipeline;

namespace {

TEST(IndexQueue, KeepsTheNewestAndDropsTheOldest) {
  IndexQueue q(1);
  EXPECT_EQ(q.pool_size(), 3u);
  std::vector<int> payload(q.pool_size(), -1);
  for (int v = 0; v < 5; ++v) {
    const uint32_t i = q.acquire();
    payload[i] = v;
    q.publish(i);
  }
  auto i = q.pop();
  ASSERT_TRUE(i);
  EXPECT_EQ(payload[*i], 4) << "the consumer sees the newest item";
  EXPECT_EQ(q.dropped(), 4u);
  EXPECT_FALSE(q.pop());
  q.release(*i);
}

TEST(IndexQueue, InOrderWithinCapacity) {
  IndexQueue q(3);
  std::vector<int> payload(q.pool_size(), -1);
  for (int v = 0; v < 3; ++v) {
    const uint32_t i = q.acquire();
    payload[i] = v;
    q.publish(i);
  }
  for (int v = 0; v < 3; ++v) {
    auto i = q.pop();
    ASSERT_TRUE(i);
    EXPECT_EQ(payload[*i], v);
    q.release(*i);
  }
  EXPECT_EQ(q.dropped(), 0u);
}

// Two threads: the producer fills slots with increasing numbers as fast as it can; the consumer checks
// it never sees a slot the producer is writing (each slot carries an owner flag), never goes backwards,
// and that everything is either consumed or counted as dropped.
TEST(IndexQueue, TwoThreadsNeverShareASlot) {
  for (size_t capacity : {size_t{1}, size_t{2}, size_t{4}}) {
    IndexQueue q(capacity);
    struct Slot {
      std::atomic<int> owner{0};  // 1 producer, 2 queued, 3 consumer
      uint64_t value = 0;
    };
    std::vector<Slot> slots(q.pool_size());
    constexpr uint64_t kItems = 200000;
    std::atomic<bool> done{false};
    std::atomic<int> errors{0};
    uint64_t consumed = 0;
    std::thread consumer([&] {
      uint64_t last = 0;
      for (;;) {
        auto i = q.pop();
        if (!i) {
          if (done.load()) {
            if (!(i = q.pop())) break;
          } else {
            continue;
          }
        }
        int expected = 2;
        if (!slots[*i].owner.compare_exchange_strong(expected, 3)) errors++;
        if (slots[*i].value <= last) errors++;
        last = slots[*i].value;
        ++consumed;
        slots[*i].owner.store(0);
        q.release(*i);
      }
    });
    for (uint64_t v = 1; v <= kItems; ++v) {
      const uint32_t i = q.acquire();
      // A slot taken back from the queue was "queued"; a free one was free: either way nobody else has it.
      const int prev = slots[i].owner.exchange(1);
      if (prev == 1 || prev == 3) errors++;
      slots[i].value = v;
      slots[i].owner.store(2);
      q.publish(i);
    }
    done = true;
    consumer.join();
    EXPECT_EQ(errors.load(), 0) << "capacity " << capacity;
    EXPECT_EQ(consumed + q.dropped(), kItems) << "capacity " << capacity;
    EXPECT_GT(consumed, 0u);
  }
}

TEST(Latest, ReaderSeesTheNewestValueAndItsGeneration) {
  Latest<int> box;
  int v = -1;
  EXPECT_EQ(box.read(v), 0u);
  EXPECT_EQ(v, -1);
  box.write(7);
  box.write(8);
  EXPECT_EQ(box.read(v), 2u);
  EXPECT_EQ(v, 8);
  EXPECT_EQ(box.read(v), 2u) << "nothing new";
  box.write(9);
  EXPECT_EQ(box.read(v), 3u);
  EXPECT_EQ(v, 9);
}

TEST(Latest, NoTornValuesUnderTwoThreads) {
  struct Pair {
    uint64_t a = 0, b = ~uint64_t{0};
    uint64_t pad[6]{};
  };
  Latest<Pair> box;
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (uint64_t i = 1; i <= 300000; ++i) box.write(Pair{i, ~i, {}});
    done = true;
  });
  uint64_t last_gen = 0, last_a = 0, reads = 0;
  int torn = 0, backwards = 0;
  while (!done.load() || reads < 10) {
    Pair p;
    const uint64_t g = box.read(p);
    if (g == 0) continue;
    ++reads;
    if (p.b != ~p.a) ++torn;
    if (g < last_gen || p.a < last_a) ++backwards;
    last_gen = g, last_a = p.a;
  }
  writer.join();
  Pair p;
  EXPECT_EQ(box.read(p), 300000u);
  EXPECT_EQ(p.a, 300000u);
  EXPECT_EQ(torn, 0);
  EXPECT_EQ(backwards, 0);
}

TEST(Waker, NotifyWakesAWait) {
  Waker w;
  EXPECT_FALSE(w.wait(0));
  w.notify();
  w.notify();
  EXPECT_TRUE(w.wait(0));
  EXPECT_FALSE(w.wait(0)) << "one wait clears every pending notify";
  std::thread t([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    w.notify();
  });
  EXPECT_TRUE(w.wait(2000));
  t.join();
}

}  // namespace
