// APF / hybrid rollouts as an XLA FFI handler (CPU), batched over problems.
//
// The model is that of the JAX engine (jaxplan/apf/engine.py), step for step and in the same
// float32 operations: the closed-form force over the packed window cells, the moving
// squares, the sub-goal advance of the fusion, the goal / collision / stall / cap checks, the
// online metrics and the recorded rows. The JAX engine runs lanes in lock-step (refill,
// compaction); here every problem runs alone on one thread from start to end, so nothing is
// masked and no lane idles. Results do not depend on the batch, and they are the JAX
// engine's bits: compiled with -ffp-contract=off, every product and square root is rounded
// on its own as the engine forces XLA to, and the turning angle uses the same arctan2
// polynomial (engine.turn_atan2). The layout (rows, parameter order, codes, limits) is
// generated from jaxplan/native/layout.py.
//
// Inputs (leading axis N problems; the tables are shared):
//   bits  (M, n_words) uint32: packed window flags of every map cell of every map
//   cells (S, 2) int32: the window offsets (engine.window_cells, the centre first)
//   traj  (T, 2) float32: every trajectory point of every table row, flat
//   start (N, 2) float32; pf (N, n_pf) float32: goal, the APFParams fields, 5 per moving
//   obstacle (a_r, a_c, b_r, b_c, speed); pi (N, 3) int32: map cell base, trajectory base,
//   trajectory point count; valid (N,) bool
// Outputs: out_f (N, 12) float32 and out_i (N, 7) int32, the engine's lane rows (_F, _I), and
// rec (N * rows + 1, 2) float32 (or (1, 2) without recording): recorded positions.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string>
#include <initializer_list>
#include <vector>

#include "jaxplan_layout.h"  // generated from jaxplan/native/layout.py by the build
#include "pool.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

// The layout (lane rows, parameter order, status codes, limits, the arctan2 constants) comes
// from the generated header; nothing here spells an index or a code itself.
using namespace jaxplan_native;  // NOLINT: the generated layout

// The library's layout digest: jaxplan.native checks it against layout.fingerprint() at load.
extern "C" __attribute__((visibility("default"))) const char* JaxplanLayoutFingerprint() {
  return kLayoutFingerprint;
}

namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr float kBig = 3.0e38f;
constexpr int kNF = kNumLaneFloats, kNI = kNumLaneInts, kNP = kNumParams;

struct Config {
  int64_t h = 0, w = 0, n_words = 0, n_cells = 0, n_pf = 0, n_moving = 0;
  int64_t max_steps = 0, stall_window = 1, record = 0, record_every = 1, rows = 1;
  bool nearest = false, improved = true, goal_final = true, goal_scaled = true, rep_subgoal = false;
  bool use_traj = false;
  float turn_tol = 1e-3f, rho0_max = 2.0f;
};

struct Problem {
  float goal_r, goal_c;
  float p[kNP];
  float mov[kMaxMoving][kNumMovingFloats];
};

// force and checks at a position (engine._here)
struct Here {
  float f_r, f_c, clr_s, clr_m;
  bool hit;
};

inline float SquareGap(float x) { return x - std::min(std::max(x, -0.5f), 0.5f); }

// running fixed-order sums, as engine._fold_rows: the first row starts the sums
struct Fold {
  float a_r = 0.0f, a_c = 0.0f, b = 0.0f;
  bool started = false;
  void Add(float x, float y, float z) {
    if (!started) {
      a_r = x;
      a_c = y;
      b = z;
      started = true;
    } else {
      a_r = a_r + x;
      a_c = a_c + y;
      b = b + z;
    }
  }
};

// engine._cell_terms for one square
inline void CellTerms(bool on, float g_r, float g_c, float d2, float rho0, float inv_rho, float eps2, Fold* acc) {
  const float d = std::sqrt(std::max(d2, eps2));
  const float r = 1.0f / d;
  const float inv = r - inv_rho;
  const bool within = on && d <= rho0;
  const float c = (within && d2 > eps2) ? inv * r * r * r : 0.0f;
  acc->Add(c * g_r, c * g_c, within ? inv * inv : 0.0f);
}

// engine._nearest over n squares (flags on, gaps g, squared distances d2)
inline void Nearest(int n, const bool* on, const float* g_r, const float* g_c, const float* d2, float rho0,
                    float inv_rho, float eps2, float* o_r, float* o_c, float* o_b) {
  float m_min = kBig;
  for (int i = 0; i < n; ++i)
    if (on[i]) m_min = std::min(m_min, std::max(d2[i], eps2));
  float cnt = 0.0f;
  Fold s;
  for (int i = 0; i < n; ++i) {
    const bool tie = on[i] && std::max(d2[i], eps2) == m_min;
    cnt += tie ? 1.0f : 0.0f;
    const bool live = tie && d2[i] > eps2;
    s.Add(live ? g_r[i] : 0.0f, live ? g_c[i] : 0.0f, 0.0f);
  }
  const bool any_on = cnt > 0.0f;
  const float d = std::sqrt(any_on ? m_min : 1.0f);
  const float r = 1.0f / d;
  const float inv = r - inv_rho;
  const bool within = any_on && d <= rho0;
  const float c = within ? inv * r * r * r / (any_on ? cnt : 1.0f) : 0.0f;
  *o_r = c * s.a_r;
  *o_c = c * s.a_c;
  *o_b = within ? inv * inv : 0.0f;
}

struct DistGrad {
  float d, g_r, g_c;
};

inline DistGrad DistAndGrad(float q_r, float q_c, float t_r, float t_c, float eps2) {
  const float v_r = q_r - t_r, v_c = q_c - t_c;
  const float a = v_r * v_r, b = v_c * v_c;
  const float n2 = a + b;
  const float d = std::sqrt(std::max(n2, eps2));
  const bool live = n2 > eps2;
  return {d, live ? v_r / d : 0.0f, live ? v_c / d : 0.0f};
}

inline float Norm(float x, float y) {
  const float a = x * x, b = y * y;
  return std::sqrt(a + b);
}

// engine.turn_atan2: arctan2(y, x) for y >= 0, the same float32 operations in the same order

inline float TurnAtan2(float y, float x) {
  const float ax = std::fabs(x);
  const float hi = std::max(ax, y), lo = std::min(ax, y);
  const float a = lo / (hi > 0.0f ? hi : 1.0f);
  const bool big = a > kTanPi8;
  const float u = big ? (a - 1.0f) / (a + 1.0f) : a;
  const float z = u * u;
  float poly = kAtan[3] * z + kAtan[2];  // -ffp-contract=off: each product rounded on its own
  poly = poly * z + kAtan[1];
  poly = poly * z + kAtan[0];
  const float uz = u * z;
  float r = u + uz * poly;
  if (big) r = r + kPi4;
  if (y > ax) r = kPi2 - r;
  if (x < 0.0f) r = kPi - r;
  return r;
}

// potentials.triangle_wave: the moving obstacle's centre at time t
inline void TriangleWave(const float* m, float t, float* p_r, float* p_c) {
  const float d_r = m[kMovBr] - m[kMovAr], d_c = m[kMovBc] - m[kMovAc];
  const float length = Norm(d_r, d_c);
  const float safe = length > 0.0f ? length : 1.0f;
  const float s = std::fmod(m[kMovSpeed] * t, 2.0f * safe);  // both >= 0: jnp.mod
  const float tri = s <= safe ? s : 2.0f * safe - s;
  const float frac = length > 0.0f ? tri / safe : 0.0f;
  const float o_r = frac * d_r, o_c = frac * d_c;
  *p_r = m[kMovAr] + o_r;
  *p_c = m[kMovAc] + o_c;
}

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
    uint32_t bits = words[wd];
    while (bits) {
      const int s = static_cast<int>(32 * wd) + __builtin_ctz(bits);
      bits &= bits - 1;
      on[k] = true;
      g_r[k] = SquareGap(base_r - static_cast<float>(cells[2 * s]));
      g_c[k] = SquareGap(base_c - static_cast<float>(cells[2 * s + 1]));
      const float a = g_r[k] * g_r[k], b = g_c[k] * g_c[k];
      d2[k] = a + b;
      m_static = std::min(m_static, d2[k]);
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
    out.clr_m = std::min(out.clr_m, std::sqrt(d2[j]));
    out.hit = out.hit || (std::fabs(x_r) <= 0.5f && std::fabs(x_c) <= 0.5f);
  }
  float a_r, a_c, b;
  if (!cfg.nearest) {
    Fold acc;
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
  out.clr_s = std::min(std::sqrt(m_static), cfg.rho0_max);

  const DistGrad dg = DistAndGrad(q_r, q_c, pb.goal_r, pb.goal_c, eps2);
  float f_r, f_c;
  if (cfg.improved) {
    const DistGrad dr = (has_traj && cfg.rep_subgoal) ? DistAndGrad(q_r, q_c, tp_r, tp_c, eps2) : dg;
    const float s = std::sqrt(dr.d);
    const float half_b = 0.5f * b * (0.5f / s);
    const float x1 = s * a_r, y1 = half_b * dr.g_r;
    const float x2 = s * a_c, y2 = half_b * dr.g_c;
    f_r = p[kKRep] * (x1 - y1);
    f_c = p[kKRep] * (x2 - y2);
  } else {
    f_r = p[kKRep] * a_r;
    f_c = p[kKRep] * a_c;
  }
  float goal_gain = p[kKAtt];
  if (has_traj) {
    const float v_r = tp_r - q_r, v_c = tp_c - q_c;
    if (cfg.goal_scaled) {
      const float gain = p[kKAttTra] * dg.d;
      const float sq_r = v_r * v_r, sq_c = v_c * v_c;
      const float extra = 0.5f * p[kKAttTra] * (sq_r + sq_c);
      const float u_r = gain * v_r, w_r = extra * dg.g_r;
      const float u_c = gain * v_c, w_c = extra * dg.g_c;
      f_r = f_r + u_r - w_r;
      f_c = f_c + u_c - w_c;
    } else {
      const float u_r = p[kKAttTra] * v_r, u_c = p[kKAttTra] * v_c;
      f_r = f_r + u_r;
      f_c = f_c + u_c;
    }
    if (cfg.goal_final) goal_gain = final ? p[kKAtt] : 0.0f;
  }
  const float u_r = goal_gain * (pb.goal_r - q_r), u_c = goal_gain * (pb.goal_c - q_c);
  out.f_r = f_r + u_r;
  out.f_c = f_c + u_c;
  return out;
}

// engine._menger: three-point curvature 4 * area / (|ab| |bc| |ca|)
inline float Menger(float a_r, float a_c, float b_r, float b_c, float c_r, float c_c) {
  const float ab_r = b_r - a_r, ab_c = b_c - a_c;
  const float bc_r = c_r - b_r, bc_c = c_c - b_c;
  const float ca_r = a_r - c_r, ca_c = a_c - c_c;
  const float x = ab_r * bc_c, y = ab_c * bc_r;
  const float cross = std::fabs(x - y);
  float den = Norm(ab_r, ab_c) * Norm(bc_r, bc_c);
  den = den * Norm(ca_r, ca_c);
  return den > 1e-12f ? 2.0f * cross / den : 0.0f;
}

struct Inputs {
  const uint32_t* bits;
  const int32_t* cells;
  const float* traj;
  int64_t n_traj_rows;
  const float* start;
  const float* pf;
  const int32_t* pi;
  const bool* valid;
  int64_t n_bits_rows;
};

struct Outputs {
  float* f;
  int32_t* i;
  float* rec;
};

// One problem in flight: its lane rows (engine._F, engine._I), its data and its stall ring.
struct Run {
  int64_t n = -1;  // problem index, -1: slot free
  float f[kNF];
  int32_t iv[kNI];
  Problem pb;
  int32_t cell_base = 0, traj_base = 0, n_traj = 0;
  float stall_dist = 0.0f, dt = 0.0f;
  float* ring = nullptr;  // 2 * stall_window floats
};

void Finish(const Outputs& out, Run& run) {
  std::memcpy(out.f + run.n * kNF, run.f, sizeof(run.f));
  std::memcpy(out.i + run.n * kNI, run.iv, sizeof(run.iv));
  run.n = -1;
}

// The window words of the cell holding (q_r, q_c) (clamped into the map, as the engine's
// gather clamps), and whether the point lies inside the map.
inline const uint32_t* WordsAt(const Config& cfg, const uint32_t* bits, int64_t n_bits_rows, int32_t cell_base,
                               float q_r, float q_c, int32_t* cl_r, int32_t* cl_c, bool* inside) {
  const int32_t h = static_cast<int32_t>(cfg.h), w = static_cast<int32_t>(cfg.w);
  const int32_t cell_r = static_cast<int32_t>(std::floor(q_r + 0.5f));
  const int32_t cell_c = static_cast<int32_t>(std::floor(q_c + 0.5f));
  *inside = cell_r >= 0 && cell_r < h && cell_c >= 0 && cell_c < w;
  *cl_r = std::min(std::max(cell_r, 0), h - 1);
  *cl_c = std::min(std::max(cell_c, 0), w - 1);
  int64_t row = int64_t{cell_base} + int64_t{*cl_r} * w + *cl_c;
  row = std::min(std::max<int64_t>(row, 0), n_bits_rows - 1);
  return bits + row * cfg.n_words;
}

// A problem's goal, parameters and moving obstacles from its packed row of pf.
void LoadProblem(const Config& cfg, const float* row, Problem* pb) {
  pb->goal_r = row[kGoalR];
  pb->goal_c = row[kGoalC];
  for (int k = 0; k < kNP; ++k) pb->p[k] = row[kFirstParam + k];
  for (int64_t m = 0; m < cfg.n_moving; ++m)
    for (int k = 0; k < kNumMovingFloats; ++k) pb->mov[m][k] = row[kFirstMoving + kNumMovingFloats * m + k];
}

// Loads problem n into `run` (its ring kept); an invalid problem is finished at once.
void Start(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, Run& run) {
  run.n = n;
  const float st_r = in.start[2 * n], st_c = in.start[2 * n + 1];
  std::fill(run.f, run.f + kNF, 0.0f);  // rows not named here start at 0, as in engine.load
  std::fill(run.iv, run.iv + kNI, 0);
  run.f[kQR] = run.f[kPrevR] = st_r;
  run.f[kQC] = run.f[kPrevC] = st_c;
  run.f[kClrS] = run.f[kClrM] = kInf;
  run.iv[kProb] = static_cast<int32_t>(n);
  run.iv[kStatus] = kOutOfSteps;
  if (cfg.record != kRecordNone) std::fill(out.rec + 2 * n * cfg.rows, out.rec + 2 * (n + 1) * cfg.rows, 0.0f);
  if (!in.valid[n]) {
    run.iv[kDone] = 1;
    run.iv[kStatus] = kInvalidInput;
    Finish(out, run);
    return;
  }
  Problem& pb = run.pb;
  LoadProblem(cfg, in.pf + n * cfg.n_pf, &pb);
  const int32_t* pi = in.pi + kNumProblemInts * n;
  run.cell_base = pi[kCellBase];
  run.traj_base = pi[kTrajBase];
  run.n_traj = pi[kNTraj];
  run.stall_dist = pb.p[kStallRatio] * static_cast<float>(cfg.stall_window) * pb.p[kStepApf];
  run.dt = pb.p[kStepApf] / pb.p[kRobotSpeed];
}

// One step of a started problem (engine._make_runner.step for one lane); finishes it at its end.
inline void Step(const Config& cfg, const Inputs& in, const Outputs& out, Run& run) {
  float* f = run.f;
  int32_t* iv = run.iv;
  const Problem& pb = run.pb;
  const float* p = pb.p;
  const int64_t n = run.n;
  const int64_t win = cfg.stall_window, cap = cfg.max_steps, rows = cfg.rows;
  const int64_t rec_k = cfg.record == kRecordFull ? 1 : cfg.record_every;
  const int32_t n_traj = run.n_traj, traj_base = run.traj_base;
  const int32_t last = std::max(n_traj - 1, 0);
  const auto point = [&](int32_t j, float* r, float* c) {
    // a gather clamps its index into the table, as XLA's does
    const int64_t k = std::min<int64_t>(std::max<int64_t>(int64_t{traj_base} + j, 0), in.n_traj_rows - 1);
    *r = in.traj[2 * k];
    *c = in.traj[2 * k + 1];
  };
  {
    const float q_r = f[kQR], q_c = f[kQC];
    int32_t cl_r, cl_c;
    bool inside;
    const uint32_t* words = WordsAt(cfg, in.bits, in.n_bits_rows, run.cell_base, q_r, q_c, &cl_r, &cl_c, &inside);

    int32_t sub = iv[kSub];
    float tp_r = 0.0f, tp_c = 0.0f;
    bool final = false;
    if (cfg.use_traj) {
      const auto near = [&](float r, float c, int32_t j) {
        return j < last && Norm(r - q_r, c - q_c) < p[kRho0Tra];
      };
      point(sub, &tp_r, &tp_c);
      while (near(tp_r, tp_c, sub)) {
        ++sub;
        point(sub, &tp_r, &tp_c);
      }
      final = sub >= n_traj - 1;
    }
    const Here hr = Force(cfg, in.cells, words, q_r, q_c, f[kT], cl_r, cl_c, inside, pb, cfg.use_traj, tp_r,
                          tp_c, final);
    const bool reached = Norm(q_r - pb.goal_r, q_c - pb.goal_c) <= p[kGoalTol];
    const int64_t steps = iv[kSteps];
    float* back = run.ring + 2 * (steps % win);
    const float disp = Norm(q_r - back[0], q_c - back[1]);
    const bool stalled = steps >= win && disp < run.stall_dist;
    back[0] = q_r;
    back[1] = q_c;
    const bool end = hr.hit || reached || stalled || steps >= cap;
    if (cfg.record != kRecordNone) {
      const bool on_row = steps % rec_k == 0;
      if (on_row || end) {
        const int64_t r = steps / rec_k + (on_row ? 0 : 1);
        float* dst = out.rec + 2 * (n * rows + r);
        dst[0] = q_r;
        dst[1] = q_c;
      }
    }
    f[kClrS] = std::min(f[kClrS], hr.clr_s);
    f[kClrM] = std::min(f[kClrM], hr.clr_m);
    iv[kSub] = sub;
    if (end) {
      iv[kDone] = 1;
      iv[kStatus] = hr.hit ? kCollision : reached ? kOk : stalled ? kStalled : kOutOfSteps;
      Finish(out, run);
      return;
    }
    // move
    const float fn = Norm(hr.f_r, hr.f_c);
    const bool pos = fn > 1e-12f;
    const float safe = pos ? fn : 1.0f;
    const float s_r = p[kStepApf] * (pos ? hr.f_r / safe : 0.0f);
    const float s_c = p[kStepApf] * (pos ? hr.f_c / safe : 0.0f);
    const float q1_r = q_r + s_r, q1_c = q_c + s_c;
    const float v_r = q1_r - q_r, v_c = q1_c - q_c;
    const float seg = Norm(v_r, v_c);
    const bool moved = seg > 1e-6f;
    const float h_r = f[kHeadR], h_c = f[kHeadC];
    const bool has_head = iv[kHasHead] == 1;
    float dth = 0.0f;
    if (moved && has_head) {
      const float x = h_r * v_c, y = h_c * v_r, u = h_r * v_r, z = h_c * v_c;
      dth = TurnAtan2(std::fabs(x - y), u + z);
    }
    const float curv = steps >= 1 ? Menger(f[kPrevR], f[kPrevC], q_r, q_c, q1_r, q1_c) : 0.0f;
    f[kQR] = q1_r;
    f[kQC] = q1_c;
    f[kT] = f[kT] + run.dt;
    f[kLength] = f[kLength] + seg;
    f[kTurn] = f[kTurn] + dth;
    f[kMaxCurv] = std::max(f[kMaxCurv], curv);
    f[kPrevR] = q_r;
    f[kPrevC] = q_c;
    if (moved) {
      f[kHeadR] = v_r;
      f[kHeadC] = v_c;
    }
    iv[kSteps] = static_cast<int32_t>(steps + 1);
    iv[kNTurns] += dth > cfg.turn_tol ? 1 : 0;
    iv[kHasHead] = (has_head || moved) ? 1 : 0;
  }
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
void SetModel(Config* cfg, int64_t h, int64_t w, int64_t repulsion, int64_t improved, int64_t goal_final,
              int64_t goal_scaled, int64_t rep_subgoal, int64_t use_traj, int64_t n_moving, float rho0_max) {
  cfg->h = h;
  cfg->w = w;
  cfg->nearest = repulsion == kRepulsionNearest;
  cfg->improved = improved != 0;
  cfg->goal_final = goal_final != 0;
  cfg->goal_scaled = goal_scaled != 0;
  cfg->rep_subgoal = rep_subgoal != 0;
  cfg->use_traj = use_traj != 0;
  cfg->n_moving = n_moving;
  cfg->rho0_max = rho0_max;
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
  const int32_t* c = cells.typed_data();
  for (int64_t s = 0; s < cfg->n_cells; ++s) {
    if (std::abs(c[2 * s]) > kMaxWindowOffset || std::abs(c[2 * s + 1]) > kMaxWindowOffset)
      return "window offsets beyond " + std::to_string(kMaxWindowOffset) + " cells";
  }
  return "";
}

ffi::Error ApfImpl(ffi::Buffer<ffi::U32> bits, ffi::Buffer<ffi::S32> cells, ffi::Buffer<ffi::F32> traj,
                   ffi::Buffer<ffi::F32> start, ffi::Buffer<ffi::F32> pf, ffi::Buffer<ffi::S32> pi,
                   ffi::Buffer<ffi::PRED> valid, int64_t h, int64_t w, int64_t max_steps, int64_t stall_window,
                   int64_t record, int64_t record_every, int64_t repulsion, int64_t improved, int64_t goal_final,
                   int64_t goal_scaled, int64_t rep_subgoal, int64_t use_traj, int64_t n_moving, float turn_tol,
                   float rho0_max, ffi::ResultBuffer<ffi::F32> out_f, ffi::ResultBuffer<ffi::S32> out_i,
                   ffi::ResultBuffer<ffi::F32> rec) {
  const auto bad = [](const std::string& what) {
    return ffi::Error::InvalidArgument("jaxplan native apf: " + what);
  };
  Config cfg;
  SetModel(&cfg, h, w, repulsion, improved, goal_final, goal_scaled, rep_subgoal, use_traj, n_moving, rho0_max);
  cfg.max_steps = max_steps;
  cfg.stall_window = stall_window;
  cfg.record = record;
  cfg.record_every = record_every;
  cfg.turn_tol = turn_tol;
  if (const std::string why = CheckTables(&cfg, bits, cells); !why.empty()) return bad(why);
  if (max_steps < 0 || stall_window < 1 || record_every < 1) return bad("bad config");
  if (record != kRecordNone && record != kRecordEveryK && record != kRecordFull) return bad("bad record code");
  const auto sd = start.dimensions();
  if (!Shape(sd, {-1, 2})) return bad("start must be (N, 2)");
  const int64_t n = sd[0];
  const auto bd = bits.dimensions();
  const auto td = traj.dimensions();
  if (!Shape(td, {-1, 2}) || td[0] < 1) return bad("traj must be (T, 2) with T >= 1");
  const auto pd = pf.dimensions();
  if (!Shape(pd, {n, kFirstMoving + kNumMovingFloats * n_moving}))
    return bad("pf must be (N, goal + parameters + 5 per moving obstacle)");
  cfg.n_pf = pd[1];
  if (!Shape(pi.dimensions(), {n, kNumProblemInts})) return bad("pi must be (N, 3)");
  if (!Shape(valid.dimensions(), {n})) return bad("valid must be (N,)");
  if (!Shape(out_f->dimensions(), {n, kNF}) || !Shape(out_i->dimensions(), {n, kNI})) return bad("output shapes");
  if (record != kRecordNone) {
    cfg.rows = record == kRecordFull ? max_steps + 1 : (max_steps + record_every - 1) / record_every + 1;
    if (!Shape(rec->dimensions(), {n * cfg.rows + 1, 2})) return bad("rec must be (N * rows + 1, 2)");
    rec->typed_data()[2 * n * cfg.rows] = 0.0f;
    rec->typed_data()[2 * n * cfg.rows + 1] = 0.0f;
  } else {
    if (!Shape(rec->dimensions(), {1, 2})) return bad("rec must be (1, 2) without recording");
    rec->typed_data()[0] = 0.0f;
    rec->typed_data()[1] = 0.0f;
  }
  if (n == 0) return ffi::Error::Success();
  const int32_t* c = cells.typed_data();
  Inputs in{bits.typed_data(), c,         traj.typed_data(), td[0],   start.typed_data(),
            pf.typed_data(),   pi.typed_data(), valid.typed_data(), bd[0]};
  Outputs out{out_f->typed_data(), out_i->typed_data(), rec->typed_data()};
  // blocks of kBlock problems are the pool's lanes (a rollout: hundreds of steps)
  constexpr int64_t kBlock = 16;
  const int64_t blocks = (n + kBlock - 1) / kBlock;
  const int threads = jaxplan_native::NumThreads(blocks, n * 1024);
  const std::string err = jaxplan_native::RunLanes("apf", blocks, 1, threads, [&](int64_t b) {
    thread_local std::vector<float> ring;
    RunBlock(cfg, in, out, b * kBlock, std::min(n, (b + 1) * kBlock), ring);
  });
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

// The force and the checks at N points (engine.force_at, one point per row): out (N, 5) is
// (f_r, f_c, clr_s, clr_m, hit). For the tests, which hold this force against jax.grad of
// the potentials and against the JAX engine's, bit for bit.
ffi::Error ForceImpl(ffi::Buffer<ffi::U32> bits, ffi::Buffer<ffi::S32> cells, ffi::Buffer<ffi::F32> q,
                     ffi::Buffer<ffi::F32> t, ffi::Buffer<ffi::F32> pf, ffi::Buffer<ffi::S32> pi,
                     ffi::Buffer<ffi::F32> traj_pt, ffi::Buffer<ffi::PRED> final, int64_t h, int64_t w,
                     int64_t repulsion, int64_t improved, int64_t goal_final, int64_t goal_scaled,
                     int64_t rep_subgoal, int64_t use_traj, int64_t n_moving, float rho0_max,
                     ffi::ResultBuffer<ffi::F32> out) {
  const auto bad = [](const std::string& what) {
    return ffi::Error::InvalidArgument("jaxplan native apf force: " + what);
  };
  Config cfg;
  SetModel(&cfg, h, w, repulsion, improved, goal_final, goal_scaled, rep_subgoal, use_traj, n_moving, rho0_max);
  if (const std::string why = CheckTables(&cfg, bits, cells); !why.empty()) return bad(why);
  const auto qd = q.dimensions();
  if (!Shape(qd, {-1, 2})) return bad("q must be (N, 2)");
  const int64_t n = qd[0];
  const auto bd = bits.dimensions();
  if (!Shape(pf.dimensions(), {n, kFirstMoving + kNumMovingFloats * n_moving})) return bad("pf shape");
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
                                  .Attr<int64_t>("h")
                                  .Attr<int64_t>("w")
                                  .Attr<int64_t>("repulsion")
                                  .Attr<int64_t>("improved")
                                  .Attr<int64_t>("goal_final")
                                  .Attr<int64_t>("goal_scaled")
                                  .Attr<int64_t>("rep_subgoal")
                                  .Attr<int64_t>("use_traj")
                                  .Attr<int64_t>("n_moving")
                                  .Attr<float>("rho0_max")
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
                                  .Attr<int64_t>("h")
                                  .Attr<int64_t>("w")
                                  .Attr<int64_t>("max_steps")
                                  .Attr<int64_t>("stall_window")
                                  .Attr<int64_t>("record")  // 0 none, 1 every_k, 2 full
                                  .Attr<int64_t>("record_every")
                                  .Attr<int64_t>("repulsion")  // 0 sum, 1 nearest
                                  .Attr<int64_t>("improved")
                                  .Attr<int64_t>("goal_final")
                                  .Attr<int64_t>("goal_scaled")
                                  .Attr<int64_t>("rep_subgoal")
                                  .Attr<int64_t>("use_traj")
                                  .Attr<int64_t>("n_moving")
                                  .Attr<float>("turn_tol")
                                  .Attr<float>("rho0_max")
                                  .Ret<ffi::Buffer<ffi::F32>>()   // out_f (N, 12)
                                  .Ret<ffi::Buffer<ffi::S32>>()   // out_i (N, 7)
                                  .Ret<ffi::Buffer<ffi::F32>>());  // rec
