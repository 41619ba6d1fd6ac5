// The APF / hybrid step model shared by the scalar rollout kernel (apf.cc) and its vector
// forms (apf_lanes.h, at 8 lanes in apf_avx2.cc and 16 in apf_avx512.cc): the data of a call,
// the per-problem state, and the step's float32 arithmetic written once as templates over the
// lane type V (float, one problem; or a vector of kLanes floats, that many problems at once)
// and its mask type (bool; or a vector of int32 masks).
//
// Every operation is IEEE-exact per lane (+, -, *, /, sqrt, min, max, abs, select), in the
// same order for every lane type, so a problem's bits do not depend on which form steps it.
// min / max keep std::min / std::max's operand order (what they return for NaN or signed
// zeros), and a masked update keeps the old value where the mask is off (never adds +0.0).
//
// This header is compiled into three translation units with different instruction sets:
// every function here has internal linkage (an unnamed namespace) and nothing uses the
// standard library's inline templates, so no out-of-line copy built for AVX2 or AVX-512 can be
// shared with the baseline code by the linker.

#ifndef JAXPLAN_NATIVE_APF_MODEL_H_
#define JAXPLAN_NATIVE_APF_MODEL_H_

#include <cstdint>
#include <cstring>

#include "convert.h"
#include "f32.h"  // the lane types and the float32 formulas shared with the Python side
#include "jaxplan_layout.h"  // generated from jaxplan/native/layout.py by the build

namespace jaxplan_apf {

// The model's options and sizes of one kernel call.
struct Config {
  int64_t h = 0, w = 0, n_words = 0, n_cells = 0, n_pf = 0, n_moving = 0;
  int64_t max_steps = 0, stall_window = 1, record = 0, record_every = 1, rows = 1;
  int64_t rec_k = 1;  // the recorded rows' period: 1 for record="full", record_every for "every_k"
  bool nearest = false, improved = true, goal_final = true, goal_scaled = true, rep_subgoal = false;
  bool use_traj = false;
  float turn_tol = 1e-3f, rho0_max = 2.0f;
  uint32_t last_word_mask = ~0u;  // the bits of the last window word that name cells (< n_cells)
};

// Word wd of a cell's window flags, without the bits past the window's last cell (the engine
// unpacks only the window's cells, so such bits in the table are ignored, never an index).
inline uint32_t WindowWord(const Config& cfg, const uint32_t* words, int64_t wd) {
  return wd + 1 == cfg.n_words ? words[wd] & cfg.last_word_mask : words[wd];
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

// The vector forms (apf_lanes.h): RunLanes8 (apf_avx2.cc) and RunLanes16 (apf_avx512.cc) run
// problems from the shared counter `*next` (claimed one at a time, atomically) until there are
// none below `n`, 8 or 16 at a time, refilling a lane as soon as its problem ends. `ring` holds
// lanes * 2 * stall_window floats. Each returns false if this build has no such form (then
// nothing was run).
bool RunLanes8(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, int64_t* next, float* ring);
bool RunLanes16(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, int64_t* next, float* ring);

}  // namespace jaxplan_apf

namespace {

using namespace jaxplan_native;  // NOLINT: the generated layout
using jaxplan_apf::Config;
using jaxplan_apf::Inputs;
using jaxplan_apf::Outputs;

constexpr float kInf = __builtin_inff();
constexpr float kBig = 3.0e38f;
constexpr int kNF = kNumLaneFloats, kNI = kNumLaneInts, kNP = kNumParams;

// ---- the step's arithmetic, for either lane type ----

// running fixed-order sums, as engine._fold_rows: the first row (mask on) starts the sums;
// where the mask is off the sums are kept as they are
template <class V>
struct Fold {
  V a_r = K<V>(0.0f), a_c = K<V>(0.0f), b = K<V>(0.0f);
  MaskOf<V> started = MaskOf<V>{};
  void Add(MaskOf<V> on, V x, V y, V z) {
    a_r = Sel(on, Sel(started, a_r + x, x), a_r);
    a_c = Sel(on, Sel(started, a_c + y, y), a_c);
    b = Sel(on, Sel(started, b + z, z), b);
    started = Or(started, on);
  }
};

// engine._cell_terms for one square (mask on: the square exists)
template <class V>
inline void CellTerms(MaskOf<V> on, V g_r, V g_c, V d2, V rho0, V inv_rho, V eps2, Fold<V>* acc) {
  const V d = Sqrt(Max(d2, eps2));
  const V r = K<V>(1.0f) / d;
  const V inv = r - inv_rho;
  const MaskOf<V> within = And(on, d <= rho0);
  const V c = Sel(And(within, d2 > eps2), inv * r * r * r, K<V>(0.0f));
  acc->Add(on, c * g_r, c * g_c, Sel(within, inv * inv, K<V>(0.0f)));
}

// engine._nearest over n squares (masks on, gaps g, squared distances d2)
template <class V>
inline void Nearest(int n, const MaskOf<V>* on, const V* g_r, const V* g_c, const V* d2, V rho0, V inv_rho, V eps2,
                    V* o_r, V* o_c, V* o_b) {
  V m_min = K<V>(kBig);
  for (int i = 0; i < n; ++i) m_min = Sel(on[i], Min(m_min, Max(d2[i], eps2)), m_min);
  V cnt = K<V>(0.0f);
  Fold<V> s;
  for (int i = 0; i < n; ++i) {
    const MaskOf<V> tie = And(on[i], Max(d2[i], eps2) == m_min);
    cnt = Sel(on[i], cnt + Sel(tie, K<V>(1.0f), K<V>(0.0f)), cnt);
    const MaskOf<V> live = And(tie, d2[i] > eps2);
    s.Add(on[i], Sel(live, g_r[i], K<V>(0.0f)), Sel(live, g_c[i], K<V>(0.0f)), K<V>(0.0f));
  }
  const MaskOf<V> any_on = cnt > K<V>(0.0f);
  const V d = Sqrt(Sel(any_on, m_min, K<V>(1.0f)));
  const V r = K<V>(1.0f) / d;
  const V inv = r - inv_rho;
  const MaskOf<V> within = And(any_on, d <= rho0);
  const V c = Sel(within, inv * r * r * r / Sel(any_on, cnt, K<V>(1.0f)), K<V>(0.0f));
  *o_r = c * s.a_r;
  *o_c = c * s.a_c;
  *o_b = Sel(within, inv * inv, K<V>(0.0f));
}

template <class V>
struct DistGrad {
  V d, g_r, g_c;
};

template <class V>
inline DistGrad<V> DistAndGrad(V q_r, V q_c, V t_r, V t_c, V eps2) {
  const V v_r = q_r - t_r, v_c = q_c - t_c;
  const V a = v_r * v_r, b = v_c * v_c;
  const V n2 = a + b;
  const V d = Sqrt(Max(n2, eps2));
  const MaskOf<V> live = n2 > eps2;
  return {d, Sel(live, v_r / d, K<V>(0.0f)), Sel(live, v_c / d, K<V>(0.0f))};
}

// The problem's gains, one value per lane.
template <class V>
struct Gains {
  V goal_r, goal_c, p[kNP];
};

// engine._here after the repulsion sums (a_r, a_c, b): the repulsive, trajectory and goal
// terms of the force at q (tp: the sub-goal, where has_traj; final: it is the last point)
template <class V>
inline void ForceTail(const Config& cfg, const Gains<V>& g, V q_r, V q_c, V a_r, V a_c, V b, bool has_traj, V tp_r,
                      V tp_c, MaskOf<V> final, V* o_r, V* o_c) {
  const V* p = g.p;
  const V eps2 = p[kEps] * p[kEps];
  const DistGrad<V> dg = DistAndGrad(q_r, q_c, g.goal_r, g.goal_c, eps2);
  V f_r, f_c;
  if (cfg.improved) {
    const DistGrad<V> dr = (has_traj && cfg.rep_subgoal) ? DistAndGrad(q_r, q_c, tp_r, tp_c, eps2) : dg;
    const V s = Sqrt(dr.d);
    const V half_b = K<V>(0.5f) * b * (K<V>(0.5f) / s);
    const V x1 = s * a_r, y1 = half_b * dr.g_r;
    const V x2 = s * a_c, y2 = half_b * dr.g_c;
    f_r = p[kKRep] * (x1 - y1);
    f_c = p[kKRep] * (x2 - y2);
  } else {
    f_r = p[kKRep] * a_r;
    f_c = p[kKRep] * a_c;
  }
  V goal_gain = p[kKAtt];
  if (has_traj) {
    const V v_r = tp_r - q_r, v_c = tp_c - q_c;
    if (cfg.goal_scaled) {
      const V gain = p[kKAttTra] * dg.d;
      const V sq_r = v_r * v_r, sq_c = v_c * v_c;
      const V extra = K<V>(0.5f) * p[kKAttTra] * (sq_r + sq_c);
      const V u_r = gain * v_r, w_r = extra * dg.g_r;
      const V u_c = gain * v_c, w_c = extra * dg.g_c;
      f_r = f_r + u_r - w_r;
      f_c = f_c + u_c - w_c;
    } else {
      const V u_r = p[kKAttTra] * v_r, u_c = p[kKAttTra] * v_c;
      f_r = f_r + u_r;
      f_c = f_c + u_c;
    }
    if (cfg.goal_final) goal_gain = Sel(final, p[kKAtt], K<V>(0.0f));
  }
  const V u_r = goal_gain * (g.goal_r - q_r), u_c = goal_gain * (g.goal_c - q_c);
  *o_r = f_r + u_r;
  *o_c = f_c + u_c;
}

// The move of a step that did not end (engine._move and engine._lane_update): the new
// position, the step's length, turning angle and curvature, and whether it moved.
template <class V>
struct Move {
  V q1_r, q1_c, v_r, v_c, seg, dth, curv;
  MaskOf<V> moved;
};

template <class V>
inline Move<V> MoveStep(V step_apf, V f_r, V f_c, V q_r, V q_c, V prev_r, V prev_c, V h_r, V h_c, MaskOf<V> has_head,
                        MaskOf<V> past_first) {
  Move<V> m;
  const V fn = Norm(f_r, f_c);
  const MaskOf<V> pos = fn > K<V>(1e-12f);
  const V safe = Sel(pos, fn, K<V>(1.0f));
  const V s_r = step_apf * Sel(pos, f_r / safe, K<V>(0.0f));
  const V s_c = step_apf * Sel(pos, f_c / safe, K<V>(0.0f));
  m.q1_r = q_r + s_r;
  m.q1_c = q_c + s_c;
  m.v_r = m.q1_r - q_r;
  m.v_c = m.q1_c - q_c;
  m.seg = Norm(m.v_r, m.v_c);
  m.moved = m.seg > K<V>(1e-6f);
  const V x = h_r * m.v_c, y = h_c * m.v_r, u = h_r * m.v_r, z = h_c * m.v_c;
  m.dth = Sel(And(m.moved, has_head), TurnAtan2(Abs(x - y), u + z), K<V>(0.0f));
  m.curv = Sel(past_first, Menger(prev_r, prev_c, q_r, q_c, m.q1_r, m.q1_c), K<V>(0.0f));
  return m;
}

// ---- per problem (scalar in both forms) ----

struct Problem {
  float goal_r, goal_c;
  float p[kNP];
  float mov[kMaxMoving][kNumMovingFloats];
};

// potentials.triangle_wave: the moving obstacle's centre at time t
inline void TriangleWave(const float* m, float t, float* p_r, float* p_c) {
  const float d_r = m[kMovBr] - m[kMovAr], d_c = m[kMovBc] - m[kMovAc];
  const float length = Norm(d_r, d_c);
  const float safe = length > 0.0f ? length : 1.0f;
  const float s = __builtin_fmodf(m[kMovSpeed] * t, 2.0f * safe);  // both >= 0: jnp.mod
  const float tri = s <= safe ? s : 2.0f * safe - s;
  const float frac = length > 0.0f ? tri / safe : 0.0f;
  const float o_r = frac * d_r, o_c = frac * d_c;
  *p_r = m[kMovAr] + o_r;
  *p_c = m[kMovAc] + o_c;
}

// One problem in flight: its lane rows (LANE_FLOATS, LANE_INTS of apf/_engine.py), its data and its stall ring.
struct Run {
  int64_t n = -1;  // problem index, -1: slot free
  float f[kNF];
  int32_t iv[kNI];
  Problem pb;
  int32_t cell_base = 0, traj_base = 0, n_traj = 0;
  float stall_dist = 0.0f, dt = 0.0f;
  float* ring = nullptr;  // 2 * stall_window floats
  int64_t ring_at = 0;    // steps % stall_window, kept without a division
  float* rec_at = nullptr;  // the recorded row of step rec_k * (steps / rec_k)
  int64_t rec_phase = 0;    // steps % rec_k, kept without a division
};

// count (r, c) pairs at dst, all equal: four pairs per store
inline void FillPairs(float* dst, int64_t count, float r, float c) {
  typedef float Pairs4 __attribute__((vector_size(32)));
  const Pairs4 v = {r, c, r, c, r, c, r, c};
  int64_t k = 0;
  for (; k + 4 <= count; k += 4) std::memcpy(dst + 2 * k, &v, sizeof(v));
  for (; k < count; ++k) {
    dst[2 * k] = r;
    dst[2 * k + 1] = c;
  }
}

// The recorded rows past a problem's last point, filled once when it ends: each repeats that
// point (the rows of an invalid problem, which recorded none, are all 0). During the run only
// the rows of its steps are written (EndChecks).
inline void FillTail(const Config& cfg, const Outputs& out, const Run& run) {
  if (cfg.record == kRecordNone) return;
  float* rows = out.rec + 2 * run.n * cfg.rows;
  if (run.iv[kStatus] == kInvalidInput) {
    FillPairs(rows, cfg.rows, 0.0f, 0.0f);
    return;
  }
  const int64_t steps = run.iv[kSteps];
  const int64_t n_points = steps / cfg.rec_k + 1 + (steps % cfg.rec_k != 0 ? 1 : 0);  // engine.run_batch's
  const float* last = rows + 2 * (n_points - 1);
  FillPairs(rows + 2 * n_points, cfg.rows - n_points, last[0], last[1]);
}

inline void Finish(const Config& cfg, const Outputs& out, Run& run) {
  std::memcpy(out.f + run.n * kNF, run.f, sizeof(run.f));
  std::memcpy(out.i + run.n * kNI, run.iv, sizeof(run.iv));
  FillTail(cfg, out, run);
  run.n = -1;
}

inline int32_t ClampI(int32_t x, int32_t lo, int32_t hi) { return x < lo ? lo : (hi < x ? hi : x); }
inline int64_t ClampL(int64_t x, int64_t lo, int64_t hi) { return x < lo ? lo : (hi < x ? hi : x); }

// The window words of the cell holding (q_r, q_c) (clamped into the map, as the engine's
// gather clamps), and whether the point lies inside the map.
inline const uint32_t* WordsAt(const Config& cfg, const uint32_t* bits, int64_t n_bits_rows, int32_t cell_base,
                               float q_r, float q_c, int32_t* cl_r, int32_t* cl_c, bool* inside) {
  const int32_t h = static_cast<int32_t>(cfg.h), w = static_cast<int32_t>(cfg.w);
  const int32_t cell_r = ToInt32(__builtin_floorf(q_r + 0.5f));  // the engine's astype(int32)
  const int32_t cell_c = ToInt32(__builtin_floorf(q_c + 0.5f));
  *inside = cell_r >= 0 && cell_r < h && cell_c >= 0 && cell_c < w;
  *cl_r = ClampI(cell_r, 0, h - 1);
  *cl_c = ClampI(cell_c, 0, w - 1);
  int64_t row = int64_t{cell_base} + int64_t{*cl_r} * w + *cl_c;
  row = ClampL(row, 0, n_bits_rows - 1);
  return bits + row * cfg.n_words;
}

// A problem's goal, parameters and moving obstacles from its packed row of pf.
inline void LoadProblem(const Config& cfg, const float* row, Problem* pb) {
  pb->goal_r = row[kGoalR];
  pb->goal_c = row[kGoalC];
  for (int k = 0; k < kNP; ++k) pb->p[k] = row[kFirstParam + k];
  for (int64_t m = 0; m < cfg.n_moving; ++m)
    for (int k = 0; k < kNumMovingFloats; ++k) pb->mov[m][k] = row[kFirstMoving + kNumMovingFloats * m + k];
}

// Loads problem n into `run` (its ring kept); an invalid problem is finished at once.
inline void Start(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, Run& run) {
  run.n = n;
  const float st_r = in.start[2 * n], st_c = in.start[2 * n + 1];
  for (int k = 0; k < kNF; ++k) run.f[k] = 0.0f;  // rows not named here start at 0, as in engine.load
  for (int k = 0; k < kNI; ++k) run.iv[k] = 0;
  run.f[kQR] = run.f[kPrevR] = st_r;
  run.f[kQC] = run.f[kPrevC] = st_c;
  run.f[kClrS] = run.f[kClrM] = kInf;
  run.iv[kProb] = static_cast<int32_t>(n);
  run.iv[kStatus] = kOutOfSteps;
  run.ring_at = 0;
  run.rec_at = cfg.record != kRecordNone ? out.rec + 2 * n * cfg.rows : nullptr;
  run.rec_phase = 0;
  if (!in.valid[n]) {
    run.iv[kDone] = 1;
    run.iv[kStatus] = kInvalidInput;
    Finish(cfg, out, run);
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

// The sub-goal of the fusion at q (engine: advance past the points within rho0_tra, never
// past the last): updates *sub, sets the point and whether it is the last one.
inline void SubGoal(const Inputs& in, const Run& run, float q_r, float q_c, int32_t* sub, float* tp_r, float* tp_c,
                    bool* final) {
  const int32_t n_traj = run.n_traj, traj_base = run.traj_base;
  const int32_t last = n_traj - 1 > 0 ? n_traj - 1 : 0;
  const float rho0_tra = run.pb.p[kRho0Tra];
  const auto point = [&](int32_t j, float* r, float* c) {
    // a gather clamps its index into the table, as XLA's does
    const int64_t k = ClampL(int64_t{traj_base} + j, 0, in.n_traj_rows - 1);
    *r = in.traj[2 * k];
    *c = in.traj[2 * k + 1];
  };
  int32_t s = *sub;
  point(s, tp_r, tp_c);
  while (s < last && Norm(*tp_r - q_r, *tp_c - q_c) < rho0_tra) {
    ++s;
    point(s, tp_r, tp_c);
  }
  *sub = s;
  *final = s >= n_traj - 1;
}

// The recorded row of a step at q (engine._record): every rec_k-th step's row and the last one
// (the row after, between two periods); the rows past it are filled when the problem ends
// (FillTail).
inline void RecordRow(const Config& cfg, Run& run, float q_r, float q_c, bool end) {
  if (cfg.record == kRecordNone) return;
  const bool on_row = run.rec_phase == 0;
  if (on_row || end) {
    float* dst = run.rec_at + (on_row ? 0 : 2);
    dst[0] = q_r;
    dst[1] = q_c;
  }
  if (!end && ++run.rec_phase == cfg.rec_k) {
    run.rec_phase = 0;
    run.rec_at += 2;
  }
}

// The checks of a step at q after the force (engine._here, engine._stall and engine._end_status):
// goal, stall ring, cap; records the row; updates the clearances and the sub-goal. Returns
// whether the problem ends here (then its status is set, and it is finished).
inline bool EndChecks(const Config& cfg, const Outputs& out, Run& run, float q_r, float q_c, bool hit, float clr_s,
                      float clr_m, int32_t sub) {
  float* f = run.f;
  int32_t* iv = run.iv;
  const Problem& pb = run.pb;
  const int64_t win = cfg.stall_window, cap = cfg.max_steps;
  const bool reached = Norm(q_r - pb.goal_r, q_c - pb.goal_c) <= pb.p[kGoalTol];
  const int64_t steps = iv[kSteps];
  float* back = run.ring + 2 * run.ring_at;
  const float disp = Norm(q_r - back[0], q_c - back[1]);
  const bool stalled = steps >= win && disp < run.stall_dist;
  back[0] = q_r;
  back[1] = q_c;
  run.ring_at = run.ring_at + 1 == win ? 0 : run.ring_at + 1;
  const bool end = hit || reached || stalled || steps >= cap;
  RecordRow(cfg, run, q_r, q_c, end);
  f[kClrS] = Min(f[kClrS], clr_s);
  f[kClrM] = Min(f[kClrM], clr_m);
  iv[kSub] = sub;
  if (end) {
    iv[kDone] = 1;
    iv[kStatus] = hit ? kCollision : reached ? kOk : stalled ? kStalled : kOutOfSteps;
    Finish(cfg, out, run);
  }
  return end;
}

}  // namespace

#endif  // JAXPLAN_NATIVE_APF_MODEL_H_
