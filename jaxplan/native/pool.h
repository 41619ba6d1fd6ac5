// The lane pool shared by the native kernels (astar.cc, apf.cc): a process-wide set of helper
// threads that, with the calling thread, run the independent lanes of one kernel call.
//
// A call makes a Job (its lane count, a block size and `run(lane)`), submits it to the pool
// for `helpers` threads and works on it itself; lanes are claimed in blocks by an atomic
// counter, so a lane that finishes early frees its thread for the next block. The caller
// returns only when every lane is done. Per-thread scratch belongs to each kernel (through
// ThreadScratch in its `run`).

#ifndef JAXPLAN_NATIVE_POOL_H_
#define JAXPLAN_NATIVE_POOL_H_

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <cstdlib>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <new>
#include <string>
#include <thread>
#include <utility>

#ifdef __linux__
#include <sched.h>
#endif

namespace jaxplan_native {

// One kernel call's lanes, shared by the calling thread and the pool's helpers. `run` refers
// to the caller's stack; it is only called for a claimed lane, and the caller returns only
// when every lane is done, so a helper that wakes up late claims nothing and touches only
// this (reference-counted) object.
struct Job {
  std::atomic<int64_t> next{0};
  std::atomic<int64_t> done{0};
  int64_t lanes = 0, grain = 1;
  std::string name;  // the kernel, for error messages
  std::function<void(int64_t)> run;
  std::mutex mu;
  std::condition_variable cv;
  std::atomic<bool> failed{false};
  std::string err_msg;

  void Work() {
    for (;;) {
      const int64_t lo = next.fetch_add(grain, std::memory_order_relaxed);
      if (lo >= lanes) return;
      const int64_t hi = std::min(lanes, lo + grain);
      if (!failed.load(std::memory_order_relaxed)) {
        try {
          for (int64_t i = lo; i < hi; ++i) run(i);
        } catch (const std::bad_alloc&) {
          Fail("jaxplan native " + name + ": out of memory for the per-thread scratch");
        } catch (const std::exception& ex) {
          Fail("jaxplan native " + name + ": " + ex.what());
        }
      }
      if (done.fetch_add(hi - lo, std::memory_order_acq_rel) + (hi - lo) == lanes) {
        std::lock_guard<std::mutex> lock(mu);
        cv.notify_all();
      }
    }
  }

  void Fail(std::string msg) {
    std::lock_guard<std::mutex> lock(mu);
    if (!failed) err_msg = std::move(msg);
    failed = true;
  }

  void Wait() {
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return done.load(std::memory_order_acquire) == lanes; });
  }
};

// A number that differs for every kernel call of the process (per-thread scratch keyed on it
// knows when a new call starts).
inline uint64_t NextJobId() {
  static std::atomic<uint64_t> counter{0};
  return ++counter;
}

// A process-wide pool of helper threads (started on first use, never torn down: they sleep on
// a condition variable between calls). Concurrent kernel calls share it.
class Pool {
 public:
  static Pool& Get() {
    static Pool* pool = new Pool();  // leaked on purpose: no thread joins at process exit
    return *pool;
  }

  void Submit(const std::shared_ptr<Job>& job, int helpers) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      try {
        while (static_cast<int>(threads_) < helpers) {
          std::thread([this] { Loop(); }).detach();
          ++threads_;
        }
      } catch (const std::exception&) {
        // no more threads: the calling thread (and the helpers that exist) do the work
      }
      for (int i = 0; i < helpers; ++i) queue_.push_back(job);
    }
    cv_.notify_all();
  }

 private:
  void Loop() {
    for (;;) {
      std::shared_ptr<Job> job;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return !queue_.empty(); });
        job = std::move(queue_.front());
        queue_.pop_front();
      }
      job->Work();
    }
  }

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::shared_ptr<Job>> queue_;
  size_t threads_ = 0;
};

// Threads for `lanes` lanes of about `work` elementary steps in all: the cores this process
// may use ($JAXPLAN_NATIVE_THREADS overrides), one alone below ~16k steps (a thread start
// costs more than it saves), never more than the lanes.
inline int NumThreads(int64_t lanes, int64_t work) {
  int n = static_cast<int>(std::thread::hardware_concurrency());
#ifdef __linux__
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof(set), &set) == 0) n = CPU_COUNT(&set);  // the cores we may use
#endif
  if (const char* env = std::getenv("JAXPLAN_NATIVE_THREADS")) {
    const int v = std::atoi(env);
    if (v > 0) n = v;
  }
  n = std::max(1, n);
  if (lanes < 2 || work < (int64_t{1} << 14)) n = 1;
  return static_cast<int>(std::min<int64_t>(n, lanes));
}

// Runs `run(lane)` for lanes 0..lanes-1 on `threads` threads (the caller included), in blocks
// of `grain`; returns the first error message, empty if none.
inline std::string RunLanes(const std::string& name, int64_t lanes, int64_t grain, int threads,
                            std::function<void(int64_t)> run) {
  auto job = std::make_shared<Job>();
  job->lanes = lanes;
  job->grain = std::max<int64_t>(1, grain);
  job->name = name;
  job->run = std::move(run);
  if (threads > 1) Pool::Get().Submit(job, threads - 1);
  job->Work();  // the calling thread works too
  job->Wait();  // until every lane is done (not until the helpers wake up)
  return job->failed ? job->err_msg : std::string();
}

// The calling thread's own T (one per Tag), made on first use and kept for the thread's life.
// It lives on the heap behind one thread_local pointer, read once per call: a T declared
// thread_local itself, in code built as a shared library, is addressed through
// __tls_get_addr, and once the search is inlined into a lane's `run` the compiler repeats
// that call at the scratch's uses inside the loop (in the A* kernel, 17 % of a search).
template <class T, class Tag = T>
T& ThreadScratch() {
  thread_local std::unique_ptr<T> p;
  if (!p) p = std::make_unique<T>();
  return *p;
}

}  // namespace jaxplan_native

#endif  // JAXPLAN_NATIVE_POOL_H_
