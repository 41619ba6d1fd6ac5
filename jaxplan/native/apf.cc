// APF / hybrid rollouts as an XLA FFI handler (CPU), batched over problems.
//
// The model is that of the JAX engine (jaxplan/apf/_engine.py), step for step and in the same
// float32 operations: the closed-form force over the packed window cells, the moving
// squares, the sub-goal advance of the fusion, the goal / collision / stall / cap checks, the
// online metrics and the recorded rows. Its arithmetic is written once, in apf_model.h, as
// templates over the lane type. Results do not depend on the batch, and they are the JAX
// engine's bits: compiled with -ffp-contract=off, every product and square root is rounded
// on its own as the engine forces XLA to, and the turning angle uses the same arctan2
// polynomial (jaxplan._f32.turn_atan2, f32.h). The layout (rows, parameter order, codes, limits) is
// generated from jaxplan/native/layout.py.
//
// Three forms, the same bits. Where the CPU has AVX-512 (F, DQ, BW, VL; checked at run time:
// the library's baseline flags assume none) each thread steps sixteen problems at once in
// vector lanes (apf_avx512.cc), where it has AVX2 eight (apf_avx2.cc): one kernel source,
// apf_lanes.h, at two widths, refilling a lane from the call's queue as soon as its problem
// ends; masked folds keep every lane's sums in its own order, so each lane gives the scalar
// bits. Elsewhere, or with $JAXPLAN_NATIVE_SIMD=0 (or JaxplanApfSimd(0)), each problem runs
// alone on a thread from start to end (blocks of 16 problems over the pool): the scalar form,
// which is also the force at given points (JaxplanApfForce). $JAXPLAN_NATIVE_SIMD=8 caps the
// width at eight lanes.
//
// Inputs (leading axis N problems; the tables are shared):
//   bits  (M, n_words) uint32: packed window flags of every map cell of every map
//   cells (S, 2) int32: the window offsets (engine.window_cells, the centre first)
//   traj  (T, 2) float32: every trajectory point of every table row, flat
//   start (N, 2) float32; pf (N, n_pf) float32: goal, the APFParams fields, 5 per moving
//   obstacle (a_r, a_c, b_r, b_c, speed); pi (N, 3) int32: map cell base, trajectory base,
//   trajectory point count; valid (N,) bool
// Outputs: out_f (N, 12) float32 and out_i (N, 7) int32, the engine's lane rows (_F, _I), and
// rec (N, rows, 2) float32 (or (1, 2) without recording): the recorded positions, the tail past
// a problem's last point repeating it (Rollout.traj as it is returned; a problem writes the rows
// of its steps as it runs and fills its tail once when it ends).

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <string>
#include <vector>

#if defined(__linux__)
#include <sys/mman.h>
#endif

#include "apf_model.h"  // the step model shared with the vector forms (apf_lanes.h)
#include "jaxplan_layout.h"  // generated from jaxplan/native/layout.py by the build
#include "pool.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

// The layout (lane rows, parameter order, status codes, limits, the arctan2 constants) comes
// from the generated header; nothing here spells an index or a code itself.
using namespace jaxplan_native;  // NOLINT: the generated layout

// The model's static options: the attributes of both handlers (one dictionary, decoded by
// name; jaxplan/apf/_native.py's _option_attrs writes it). Codes are the layout's.
namespace jaxplan_apf {
struct Options {
  int64_t h, w;
  int64_t max_steps, stall_window, record, record_every;  // record: 0 none, 1 every_k, 2 full
  int64_t repulsion;                                      // 0 sum, 1 nearest
  int64_t improved, goal_final, goal_scaled, rep_subgoal, use_traj, n_moving;
  float turn_tol, rho0_max;
};
}  // namespace jaxplan_apf

XLA_FFI_REGISTER_STRUCT_ATTR_DECODING(jaxplan_apf::Options, ffi::StructMember<int64_t>("h"),
                                      ffi::StructMember<int64_t>("w"), ffi::StructMember<int64_t>("max_steps"),
                                      ffi::StructMember<int64_t>("stall_window"), ffi::StructMember<int64_t>("record"),
                                      ffi::StructMember<int64_t>("record_every"),
                                      ffi::StructMember<int64_t>("repulsion"), ffi::StructMember<int64_t>("improved"),
                                      ffi::StructMember<int64_t>("goal_final"),
                                      ffi::StructMember<int64_t>("goal_scaled"),
                                      ffi::StructMember<int64_t>("rep_subgoal"),
                                      ffi::StructMember<int64_t>("use_traj"), ffi::StructMember<int64_t>("n_moving"),
                                      ffi::StructMember<float>("turn_tol"), ffi::StructMember<float>("rho0_max"));

// The library's layout digest: jaxplan.native checks it against layout.fingerprint() at load.
extern "C" __attribute__((visibility("default"))) const char* JaxplanLayoutFingerprint() {
  return kLayoutFingerprint;
}

namespace {

// The rollouts' vector forms: 16 lanes where the CPU has AVX-512 (F, DQ, BW, VL), 8 where it
// has AVX2, each only if the library was built with it (checked once, at run time: the
// library's baseline flags assume neither). g_cap caps the lanes a call uses: read from
// $JAXPLAN_NATIVE_SIMD at the first call ("0": 1, the scalar form; "8": at most 8 lanes; "16"
// or anything else: the widest form), changed by JaxplanApfSimd below.
constexpr int kWidest = 1 << 30;
std::atomic<int> g_cap{-1};  // -1 not decided yet, else the most lanes a call may use

bool CpuHas(const char* what) {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_cpu_init();
  if (std::strcmp(what, "avx2") == 0) return __builtin_cpu_supports("avx2");
  return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
         __builtin_cpu_supports("avx512bw") && __builtin_cpu_supports("avx512vl");
#else
  (void)what;
  return false;
#endif
}

using RunFn = bool (*)(const Config&, const Inputs&, const Outputs&, int64_t, int64_t*, float*);

// Whether the form `run` can step here: the CPU has its instruction set and the build holds
// it (a call with no problems returns true only where it does).
bool Have(const char* isa, RunFn run) {
  if (!CpuHas(isa)) return false;
  int64_t next = 0;
  Config cfg;
  return run(cfg, Inputs{}, Outputs{}, 0, &next, nullptr);
}

bool HaveLanes8() {
  static const bool have = Have("avx2", jaxplan_apf::RunLanes8);
  return have;
}

bool HaveLanes16() {
  static const bool have = Have("avx512", jaxplan_apf::RunLanes16);
  return have;
}

int LaneCap() {
  int cap = g_cap.load(std::memory_order_relaxed);
  if (cap < 0) {
    const char* env = std::getenv("JAXPLAN_NATIVE_SIMD");
    cap = !env ? kWidest : std::strcmp(env, "0") == 0 ? 1 : std::strcmp(env, "8") == 0 ? 8 : kWidest;
    int expected = -1;
    g_cap.compare_exchange_strong(expected, cap);
    cap = g_cap.load(std::memory_order_relaxed);
  }
  return cap;
}

// The lanes the next call steps at once: 16, 8 or 1 (the scalar form).
int Lanes() {
  const int cap = LaneCap();
  if (cap >= 16 && HaveLanes16()) return 16;
  if (cap >= 8 && HaveLanes8()) return 8;
  return 1;
}

}  // namespace

// The rollouts' lane width for this process and a way to set it (for the tests and the
// benchmarks): want 0 forces the scalar kernel, 1 allows the widest form, 8 or 16 allow at
// most that many lanes, -1 only asks. Returns the lanes the next call uses: 16, 8 or 1.
extern "C" __attribute__((visibility("default"))) int JaxplanApfSimd(int want) {
  if (want == 0) g_cap.store(1);
  if (want == 1) g_cap.store(kWidest);
  if (want >= 2) g_cap.store(want);
  return Lanes();
}

// The forms this CPU and build can run, each as its lane count's bit: 1 (the scalar form,
// always) | 8 (AVX2) | 16 (AVX-512).
extern "C" __attribute__((visibility("default"))) int JaxplanApfForms() {
  return 1 | (HaveLanes8() ? 8 : 0) | (HaveLanes16() ? 16 : 0);
}

namespace {

// A large recorded output is written once, page by page, right after XLA allocated it: asking
// for transparent huge pages over it (where the system allows them) turns some 500 page faults
// per MiB into one per 2 MiB. The advice changes no byte; the whole 2 MiB pages inside the
// buffer are advised, nothing outside it.
void AdviseHugePages(void* p, size_t bytes) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  constexpr uintptr_t kHuge = uintptr_t{1} << 21;
  if (bytes < 4 * kHuge) return;
  const uintptr_t lo = (reinterpret_cast<uintptr_t>(p) + kHuge - 1) & ~(kHuge - 1);
  const uintptr_t hi = (reinterpret_cast<uintptr_t>(p) + bytes) & ~(kHuge - 1);
  if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);  // a hint: its result is not needed
#else
  (void)p;
  (void)bytes;
#endif
}

// force and checks at a position (engine._here)
struct Here {
  float f_r, f_c, clr_s, clr_m;
  bool hit;
};

Here Force(const Config& cfg, const int32_t* cells, const uint32_t* words, float q_r, float q_c, float t,
           int32_t cl_r, int32_t cl_c, bool inside, const Problem& pb, bool has_traj, float tp_r, float tp_c,
           bool final) {
  const float* p = pb.p;
  const float eps2 = p[kEps] * p[kEps];
  const float rho0 = p[kRho0];
  const float inv_rho = 1.0f / rho0;
  const int M = static_cast<int>(cfg.n_moving);
  const float base_r = q_r - static_cast<float>(cl_r), base_c = q_c - static_cast<float>(cl_c);
  // the obstacle squares of the window (in window order), then the moving ones: a free cell
  // adds exactly zero to every sum of the JAX engine and BIG to its minimum, so it is skipped
  bool on[kMaxWindowCells + kMaxMoving];
  float g_r[kMaxWindowCells + kMaxMoving], g_c[kMaxWindowCells + kMaxMoving], d2[kMaxWindowCells + kMaxMoving];
  int k = 0;
  float m_static = kBig;
  for (int64_t wd = 0; wd < cfg.n_words; ++wd) {
    uint32_t bits = WindowWord(cfg, words, wd);
    while (bits) {
      const int s = static_cast<int>(32 * wd) + __builtin_ctz(bits);
      bits &= bits - 1;
      on[k] = true;
      g_r[k] = SquareGap(base_r - static_cast<float>(cells[2 * s]));
      g_c[k] = SquareGap(base_c - static_cast<float>(cells[2 * s + 1]));
      const float a = g_r[k] * g_r[k], b = g_c[k] * g_c[k];
      d2[k] = a + b;
      m_static = Min(m_static, d2[k]);
      ++k;
    }
  }
  const int S = k;
  Here out;
  out.hit = !inside || (words[0] & 1u);  // cell 0 of the window is the robot's own
  out.clr_m = kInf;
  for (int m = 0; m < M; ++m) {
    float pr, pc;
    TriangleWave(pb.mov[m], t, &pr, &pc);
    const float x_r = q_r - pr, x_c = q_c - pc;
    const int j = S + m;
    on[j] = true;
    g_r[j] = SquareGap(x_r);
    g_c[j] = SquareGap(x_c);
    const float a = g_r[j] * g_r[j], b = g_c[j] * g_c[j];
    d2[j] = a + b;
    out.clr_m = Min(out.clr_m, Sqrt(d2[j]));
    out.hit = out.hit || (Abs(x_r) <= 0.5f && Abs(x_c) <= 0.5f);
  }
  float a_r, a_c, b;
  if (!cfg.nearest) {
    Fold<float> acc;
    for (int j = 0; j < S + M; ++j) CellTerms(on[j], g_r[j], g_c[j], d2[j], rho0, inv_rho, eps2, &acc);
    a_r = acc.a_r;
    a_c = acc.a_c;
    b = acc.b;
  } else {
    Nearest(S, on, g_r, g_c, d2, rho0, inv_rho, eps2, &a_r, &a_c, &b);
    if (M) {
      float n_r, n_c, n_b;
      Nearest(M, on + S, g_r + S, g_c + S, d2 + S, rho0, inv_rho, eps2, &n_r, &n_c, &n_b);
      a_r = a_r + n_r;
      a_c = a_c + n_c;
      b = b + n_b;
    }
  }
  out.clr_s = Min(Sqrt(m_static), cfg.rho0_max);
  Gains<float> g;
  g.goal_r = pb.goal_r;
  g.goal_c = pb.goal_c;
  for (int i = 0; i < kNP; ++i) g.p[i] = p[i];
  ForceTail(cfg, g, q_r, q_c, a_r, a_c, b, has_traj, tp_r, tp_c, final, &out.f_r, &out.f_c);
  return out;
}

// One step of a started problem (engine._make_runner.step for one lane); finishes it at its end.
inline void Step(const Config& cfg, const Inputs& in, const Outputs& out, Run& run) {
  float* f = run.f;
  int32_t* iv = run.iv;
  const float q_r = f[kQR], q_c = f[kQC];
  int32_t cl_r, cl_c;
  bool inside;
  const uint32_t* words = WordsAt(cfg, in.bits, in.n_bits_rows, run.cell_base, q_r, q_c, &cl_r, &cl_c, &inside);
  int32_t sub = iv[kSub];
  float tp_r = 0.0f, tp_c = 0.0f;
  bool final = false;
  if (cfg.use_traj) SubGoal(in, run, q_r, q_c, &sub, &tp_r, &tp_c, &final);
  const Here hr = Force(cfg, in.cells, words, q_r, q_c, f[kT], cl_r, cl_c, inside, run.pb, cfg.use_traj, tp_r,
                        tp_c, final);
  const int32_t steps = iv[kSteps];
  if (EndChecks(cfg, out, run, q_r, q_c, hr.hit, hr.clr_s, hr.clr_m, sub)) return;
  const Move<float> mv = MoveStep(run.pb.p[kStepApf], hr.f_r, hr.f_c, q_r, q_c, f[kPrevR], f[kPrevC], f[kHeadR],
                                  f[kHeadC], iv[kHasHead] == 1, steps >= 1);
  f[kQR] = mv.q1_r;
  f[kQC] = mv.q1_c;
  f[kT] = f[kT] + run.dt;
  f[kLength] = f[kLength] + mv.seg;
  f[kTurn] = f[kTurn] + mv.dth;
  f[kMaxCurv] = Max(f[kMaxCurv], mv.curv);
  f[kPrevR] = q_r;
  f[kPrevC] = q_c;
  if (mv.moved) {
    f[kHeadR] = mv.v_r;
    f[kHeadC] = mv.v_c;
  }
  iv[kSteps] = steps + 1;
  iv[kNTurns] += mv.dth > cfg.turn_tol ? 1 : 0;
  iv[kHasHead] = (iv[kHasHead] == 1 || mv.moved) ? 1 : 0;
}

// Problems lo..hi-1 on this thread, one after the other. (Alternating the steps of 4 problems
// on a thread, so that their floating-point chains could overlap, measured no faster.)
void RunBlock(const Config& cfg, const Inputs& in, const Outputs& out, int64_t lo, int64_t hi,
              std::vector<float>& ring) {
  if (static_cast<int64_t>(ring.size()) < 2 * cfg.stall_window) ring.resize(2 * cfg.stall_window);
  Run run;
  run.ring = ring.data();
  for (int64_t k = lo; k < hi; ++k) {
    Start(cfg, in, out, k, run);
    while (run.n >= 0) Step(cfg, in, out, run);
  }
}

bool Shape(ffi::AnyBuffer::Dimensions d, std::initializer_list<int64_t> want) {
  if (d.size() != want.size()) return false;
  size_t i = 0;
  for (int64_t v : want) {
    if (v >= 0 && d[i] != v) return false;
    ++i;
  }
  return true;
}

// The model's options, which both handlers receive as the same attributes.
void SetModel(Config* cfg, const jaxplan_apf::Options& o) {
  cfg->h = o.h;
  cfg->w = o.w;
  cfg->max_steps = o.max_steps;
  cfg->stall_window = o.stall_window;
  cfg->record = o.record;
  cfg->record_every = o.record_every;
  cfg->nearest = o.repulsion == kRepulsionNearest;
  cfg->improved = o.improved != 0;
  cfg->goal_final = o.goal_final != 0;
  cfg->goal_scaled = o.goal_scaled != 0;
  cfg->rep_subgoal = o.rep_subgoal != 0;
  cfg->use_traj = o.use_traj != 0;
  cfg->n_moving = o.n_moving;
  cfg->turn_tol = o.turn_tol;
  cfg->rho0_max = o.rho0_max;
}

// The checks both handlers make of the map, the moving obstacles and the window tables (and
// the window sizes they set): what is wrong, or an empty string.
std::string CheckTables(Config* cfg, const ffi::Buffer<ffi::U32>& bits, const ffi::Buffer<ffi::S32>& cells) {
  if (cfg->h < 1 || cfg->w < 1) return "empty map";
  if (cfg->n_moving < 0 || cfg->n_moving > kMaxMoving)
    return "at most " + std::to_string(kMaxMoving) + " moving obstacles";
  const auto cd = cells.dimensions();
  if (!Shape(cd, {-1, 2}) || cd[0] < 1 || cd[0] > kMaxWindowCells)
    return "cells must be (S, 2) with 1 <= S <= " + std::to_string(kMaxWindowCells);
  cfg->n_cells = cd[0];
  const auto bd = bits.dimensions();
  if (bd.size() != 2 || bd[0] < 1 || bd[1] != (cfg->n_cells + 31) / 32) return "bits must be (M, ceil(S / 32))";
  cfg->n_words = bd[1];
  cfg->last_word_mask = cfg->n_cells % 32 == 0 ? ~0u : (1u << (cfg->n_cells % 32)) - 1u;
  const int32_t* c = cells.typed_data();
  for (int64_t s = 0; s < cfg->n_cells; ++s) {
    if (std::abs(c[2 * s]) > kMaxWindowOffset || std::abs(c[2 * s + 1]) > kMaxWindowOffset)
      return "window offsets beyond " + std::to_string(kMaxWindowOffset) + " cells";
  }
  return "";
}

ffi::Error ApfImpl(ffi::Buffer<ffi::U32> bits, ffi::Buffer<ffi::S32> cells, ffi::Buffer<ffi::F32> traj,
                   ffi::Buffer<ffi::F32> start, ffi::Buffer<ffi::F32> pf, ffi::Buffer<ffi::S32> pi,
                   ffi::Buffer<ffi::PRED> valid, jaxplan_apf::Options o, ffi::ResultBuffer<ffi::F32> out_f,
                   ffi::ResultBuffer<ffi::S32> out_i, ffi::ResultBuffer<ffi::F32> rec) {
  const auto bad = [](const std::string& what) {
    return ffi::Error::InvalidArgument("jaxplan native apf: " + what);
  };
  Config cfg;
  SetModel(&cfg, o);
  if (const std::string why = CheckTables(&cfg, bits, cells); !why.empty()) return bad(why);
  // the step cap, stall window and recording period size buffers and rows: bounded far above
  // any rollout, so no size computed from them overflows
  constexpr int64_t kMaxCount = int64_t{1} << 40;
  if (cfg.max_steps < 0 || cfg.stall_window < 1 || cfg.record_every < 1 || cfg.max_steps > kMaxCount ||
      cfg.stall_window > kMaxCount || cfg.record_every > kMaxCount)
    return bad("bad config (max_steps, stall_window, record_every)");
  if (cfg.record != kRecordNone && cfg.record != kRecordEveryK && cfg.record != kRecordFull)
    return bad("bad record code");
  const auto sd = start.dimensions();
  if (!Shape(sd, {-1, 2})) return bad("start must be (N, 2)");
  const int64_t n = sd[0];
  const auto bd = bits.dimensions();
  const auto td = traj.dimensions();
  if (!Shape(td, {-1, 2}) || td[0] < 1) return bad("traj must be (T, 2) with T >= 1");
  const auto pd = pf.dimensions();
  if (!Shape(pd, {n, kFirstMoving + kNumMovingFloats * cfg.n_moving}))
    return bad("pf must be (N, goal + parameters + 5 per moving obstacle)");
  cfg.n_pf = pd[1];
  if (!Shape(pi.dimensions(), {n, kNumProblemInts})) return bad("pi must be (N, 3)");
  if (!Shape(valid.dimensions(), {n})) return bad("valid must be (N,)");
  if (!Shape(out_f->dimensions(), {n, kNF}) || !Shape(out_i->dimensions(), {n, kNI})) return bad("output shapes");
  if (cfg.record != kRecordNone) {
    cfg.rec_k = cfg.record == kRecordFull ? 1 : cfg.record_every;
    cfg.rows = (cfg.max_steps + cfg.rec_k - 1) / cfg.rec_k + 1;  // apf.record_rows
    if (!Shape(rec->dimensions(), {n, cfg.rows, 2})) return bad("rec must be (N, rows, 2)");
  } else {
    if (!Shape(rec->dimensions(), {1, 2})) return bad("rec must be (1, 2) without recording");
    rec->typed_data()[0] = 0.0f;
    rec->typed_data()[1] = 0.0f;
  }
  if (n == 0) return ffi::Error::Success();
  if (cfg.record != kRecordNone) AdviseHugePages(rec->typed_data(), sizeof(float) * 2 * n * cfg.rows);
  const int32_t* c = cells.typed_data();
  Inputs in{bits.typed_data(), c,         traj.typed_data(), td[0],   start.typed_data(),
            pf.typed_data(),   pi.typed_data(), valid.typed_data(), bd[0]};
  Outputs out{out_f->typed_data(), out_i->typed_data(), rec->typed_data()};
  // blocks of kBlock problems are the pool's lanes (a rollout: hundreds of steps)
  constexpr int64_t kBlock = 16;
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  const int threads = jaxplan_native::NumThreads(blocks, n * 1024);
  std::string err;
  if (const int lanes = Lanes(); lanes > 1) {
    // 16 or 8 problems at a time per thread, each thread refilling its lanes from one shared count
    const RunFn run = lanes == 16 ? jaxplan_apf::RunLanes16 : jaxplan_apf::RunLanes8;
    int64_t next = 0;
    err = jaxplan_native::RunLanes("apf", threads, 1, threads, [&](int64_t) {
      std::vector<float>& ring = jaxplan_native::ThreadScratch<std::vector<float>, struct LanesRing>();
      const int64_t size = 2 * lanes * cfg.stall_window;
      if (static_cast<int64_t>(ring.size()) < size) ring.resize(size);
      run(cfg, in, out, n, &next, ring.data());
    });
  } else {
    err = jaxplan_native::RunLanes("apf", blocks, 1, threads, [&](int64_t b) {
      std::vector<float>& ring = jaxplan_native::ThreadScratch<std::vector<float>, struct BlockRing>();
      RunBlock(cfg, in, out, b * kBlock, std::min(n, (b + 1) * kBlock), ring);
    });
  }
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

// The force and the checks at N points (engine.force_at, one point per row): out (N, 5) is
// (f_r, f_c, clr_s, clr_m, hit). For the tests, which hold this force against jax.grad of
// the potentials and against the JAX engine's, bit for bit.
ffi::Error ForceImpl(ffi::Buffer<ffi::U32> bits, ffi::Buffer<ffi::S32> cells, ffi::Buffer<ffi::F32> q,
                     ffi::Buffer<ffi::F32> t, ffi::Buffer<ffi::F32> pf, ffi::Buffer<ffi::S32> pi,
                     ffi::Buffer<ffi::F32> traj_pt, ffi::Buffer<ffi::PRED> final, jaxplan_apf::Options o,
                     ffi::ResultBuffer<ffi::F32> out) {
  const auto bad = [](const std::string& what) {
    return ffi::Error::InvalidArgument("jaxplan native apf force: " + what);
  };
  Config cfg;
  SetModel(&cfg, o);
  if (const std::string why = CheckTables(&cfg, bits, cells); !why.empty()) return bad(why);
  const auto qd = q.dimensions();
  if (!Shape(qd, {-1, 2})) return bad("q must be (N, 2)");
  const int64_t n = qd[0];
  const auto bd = bits.dimensions();
  if (!Shape(pf.dimensions(), {n, kFirstMoving + kNumMovingFloats * cfg.n_moving})) return bad("pf shape");
  cfg.n_pf = pf.dimensions()[1];
  if (!Shape(t.dimensions(), {n}) || !Shape(final.dimensions(), {n})) return bad("t and final must be (N,)");
  if (!Shape(pi.dimensions(), {n, kNumProblemInts}) || !Shape(traj_pt.dimensions(), {n, 2})) return bad("pi / traj_pt shape");
  if (!Shape(out->dimensions(), {n, 5})) return bad("out must be (N, 5)");
  for (int64_t i = 0; i < n; ++i) {
    Problem pb;
    LoadProblem(cfg, pf.typed_data() + i * cfg.n_pf, &pb);
    const float q_r = q.typed_data()[2 * i], q_c = q.typed_data()[2 * i + 1];
    int32_t cl_r, cl_c;
    bool inside;
    const uint32_t* words = WordsAt(cfg, bits.typed_data(), bd[0], pi.typed_data()[kNumProblemInts * i + kCellBase],
                                    q_r, q_c, &cl_r, &cl_c, &inside);
    const Here hr = Force(cfg, cells.typed_data(), words, q_r, q_c, t.typed_data()[i], cl_r, cl_c, inside, pb,
                          cfg.use_traj, traj_pt.typed_data()[2 * i], traj_pt.typed_data()[2 * i + 1],
                          final.typed_data()[i]);
    float* o = out->typed_data() + 5 * i;
    o[0] = hr.f_r;
    o[1] = hr.f_c;
    o[2] = hr.clr_s;
    o[3] = hr.clr_m;
    o[4] = hr.hit ? 1.0f : 0.0f;
  }
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanApfForce, ForceImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::U32>>()   // bits (M, n_words)
                                  .Arg<ffi::Buffer<ffi::S32>>()   // cells (S, 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // q (N, 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // t (N,)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // pf (N, n_pf)
                                  .Arg<ffi::Buffer<ffi::S32>>()   // pi (N, 3)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // traj_pt (N, 2)
                                  .Arg<ffi::Buffer<ffi::PRED>>()  // final (N,)
                                  .Attrs<jaxplan_apf::Options>()
                                  .Ret<ffi::Buffer<ffi::F32>>());  // (N, 5)

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanApf, ApfImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::U32>>()   // bits (M, n_words)
                                  .Arg<ffi::Buffer<ffi::S32>>()   // cells (S, 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // traj (T, 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // start (N, 2)
                                  .Arg<ffi::Buffer<ffi::F32>>()   // pf (N, n_pf)
                                  .Arg<ffi::Buffer<ffi::S32>>()   // pi (N, 3)
                                  .Arg<ffi::Buffer<ffi::PRED>>()  // valid (N,)
                                  .Attrs<jaxplan_apf::Options>()
                                  .Ret<ffi::Buffer<ffi::F32>>()   // out_f (N, 12)
                                  .Ret<ffi::Buffer<ffi::S32>>()   // out_i (N, 7)
                                  .Ret<ffi::Buffer<ffi::F32>>());  // rec
