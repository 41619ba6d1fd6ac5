// The vector form of the rollout kernel (apf.cc), written once for any lane width: kL problems
// stepped together in vector registers, one problem per lane, with the same model
// (apf_model.h) and so the same bits as the scalar form.
//
// Each width is its own translation unit, which defines JAXPLAN_APF_RUN (the entry's name) and,
// where the compiler targets the instruction set, JAXPLAN_APF_LANES (the width), then includes
// this file: apf_avx2.cc (8 lanes, compiled with -mavx2) and apf_avx512.cc (16 lanes, compiled
// with -mavx512f -mavx512dq -mavx512bw -mavx512vl). Never -mfma, and -ffp-contract=off as
// everywhere: no product is fused into an add. apf.cc calls a form only where the CPU reports
// its instruction set at run time; a translation unit built without it holds a stub that says so.
//
// The lanes' state rows (position, clock, metrics, counters) live in vectors while their
// problems run and go back to a problem's Run when it ends. A step of the kL lanes: in vectors,
// the lanes' map cells; per lane, in scalar code: the cell's window words, the sub-goal
// advance (a per-lane trip count), the list of the window's obstacle cells (each lane's own
// count, in window order; made again only when the lane's cell changes) and the moving
// obstacles' centres (fmod). Then in vectors: the force over the listed cells, lane j-th cell
// by j-th cell up to the largest count, masked beyond a lane's own count (a masked fold keeps
// its sums, so each lane's sums start at its first cell, as the scalar kernel's), the moving
// squares, the trajectory and goal terms, the goal / stall / cap checks (the stall ring read
// and written per lane), the move (norm, turning angle, curvature) and the metrics. Per lane
// again: the recorded row, and the end of a lane whose problem ends, which is refilled with the
// next problem of the call before the next step.

#ifndef JAXPLAN_NATIVE_APF_LANES_H_
#define JAXPLAN_NATIVE_APF_LANES_H_

#ifndef JAXPLAN_APF_RUN
#error "define JAXPLAN_APF_RUN (the entry's name) before including apf_lanes.h"
#endif

#include "apf_model.h"

#ifndef JAXPLAN_APF_LANES

bool jaxplan_apf::JAXPLAN_APF_RUN(const Config&, const Inputs&, const Outputs&, int64_t, int64_t*, float*) {
  return false;
}

#else

namespace {

constexpr int kL = JAXPLAN_APF_LANES;

// The kL lanes of one thread: the problems (their data, stall rings and recorded rows, as the
// scalar kernel's Run) and, in vectors, the lanes' state rows (LANE_FLOATS, LANE_INTS: the
// authoritative state while a problem runs, copied to its Run when it ends) and the per-step
// values.
struct Lanes {
  Run run[kL];
  FV lf[kNF];       // the lane float rows (kQR, kT, kLength, ...), lane l's problem in element l
  IV li[kNI];       // the lane int rows (kSteps, kNTurns, kHasHead 0 / 1, ...)
  IV active;        // -1 where the lane holds a problem
  FV dt, stall_dist;
  Gains<FV> gains;  // the lanes' goals and parameters (set when a lane is filled)
  FV base_r, base_c, tp_r, tp_c;
  IV final, hit0, count, sub;
  IV cl_r, cl_c;  // the lanes' map cells, clamped into the map (WordsAt)
  FV cell_r[kMaxWindowCells], cell_c[kMaxWindowCells];  // j-th obstacle cell of each lane
  float off_r[kMaxWindowCells], off_c[kMaxWindowCells];  // the window offsets as floats
  const uint32_t* words[kL];                             // each lane's window words
  const uint32_t* listed[kL];                            // the words its list was made from
  bool own[kL];                                          // its own cell is an obstacle
  FV mov_r[kMaxMoving], mov_c[kMaxMoving];               // moving obstacles' centres
  // the Nearest repulsion's per-square terms
  IV on[kMaxWindowCells + kMaxMoving];
  FV g_r[kMaxWindowCells + kMaxMoving], g_c[kMaxWindowCells + kMaxMoving], d2[kMaxWindowCells + kMaxMoving];
};

// The lanes' map cells (WordsAt's arithmetic, in vectors): the cell holding q, clamped into the
// map as the engine's gather clamps, q's offset from it, and whether q lies outside the map.
inline void Cells(const Config& cfg, Lanes& L) {
  const FV q_r = L.lf[kQR], q_c = L.lf[kQC];
  const IV cell_r = ToInt32Lanes(Floor(q_r + K<FV>(0.5f)));  // the engine's astype(int32)
  const IV cell_c = ToInt32Lanes(Floor(q_c + K<FV>(0.5f)));
  const IV h = IV{} + static_cast<int32_t>(cfg.h), w = IV{} + static_cast<int32_t>(cfg.w), zero = IV{};
  const IV inside = And(And(cell_r >= zero, cell_r < h), And(cell_c >= zero, cell_c < w));
  const IV one = IV{} + 1;
  L.cl_r = SelI(cell_r < zero, zero, SelI(h - one < cell_r, h - one, cell_r));  // ClampI
  L.cl_c = SelI(cell_c < zero, zero, SelI(w - one < cell_c, w - one, cell_c));
  L.base_r = q_r - ToFloat(L.cl_r);
  L.base_c = q_c - ToFloat(L.cl_c);
  L.hit0 = Not(inside);
}

// Per lane: the map cell, the sub-goal and the moving centres, and the window words (their
// loads, often cache misses, are issued for all lanes before any is used).
inline void Gather(const Config& cfg, const Inputs& in, Lanes& L, int l) {
  Run& run = L.run[l];
  if (run.n < 0) {
    L.count[l] = 0;
    L.words[l] = L.listed[l] = nullptr;
    return;
  }
  const float q_r = L.lf[kQR][l], q_c = L.lf[kQC][l];
  // WordsAt's row of the cell (Cells computed the cell in vectors)
  int64_t row = int64_t{run.cell_base} + int64_t{L.cl_r[l]} * cfg.w + L.cl_c[l];
  row = ClampL(row, 0, in.n_bits_rows - 1);
  const uint32_t* words = in.bits + row * cfg.n_words;
  if (words != L.listed[l]) __builtin_prefetch(words);
  L.words[l] = words;
  int32_t sub = L.li[kSub][l];
  float tp_r = 0.0f, tp_c = 0.0f;
  bool final = false;
  if (cfg.use_traj) SubGoal(in, run, q_r, q_c, &sub, &tp_r, &tp_c, &final);
  L.tp_r[l] = tp_r;
  L.tp_c[l] = tp_c;
  L.final[l] = final ? -1 : 0;
  L.sub[l] = sub;
  for (int64_t m = 0; m < cfg.n_moving; ++m) {
    float pr, pc;
    TriangleWave(run.pb.mov[m], L.lf[kT][l], &pr, &pc);
    L.mov_r[m][l] = pr;
    L.mov_c[m][l] = pc;
  }
}

// Per lane: the list of the window's obstacle cells, in window order. The robot stays in a
// cell for several steps: the list is made again only when its cell (its words) changes.
inline void ListCells(const Config& cfg, Lanes& L, int l) {
  const uint32_t* words = L.words[l];
  if (!words) return;
  if (words == L.listed[l]) {
    if (L.own[l]) L.hit0[l] = -1;
    return;
  }
  L.listed[l] = words;
  L.own[l] = words[0] & 1u;  // cell 0 of the window is the robot's own
  if (L.own[l]) L.hit0[l] = -1;
  int k = 0;
  for (int64_t wd = 0; wd < cfg.n_words; ++wd) {
    uint32_t bits = WindowWord(cfg, words, wd);
    const int base = static_cast<int>(32 * wd);
    while (bits) {
      const int s = base + __builtin_ctz(bits);
      bits &= bits - 1;
      L.cell_r[k][l] = L.off_r[s];
      L.cell_c[k][l] = L.off_c[s];
      ++k;
    }
  }
  L.count[l] = k;
}

// The force and checks of the kL lanes at their positions (Force of apf.cc, in lanes).
inline void ForceLanes(const Config& cfg, Lanes& L, FV* f_r, FV* f_c, FV* clr_s, FV* clr_m, IV* hit) {
  const FV* p = L.gains.p;
  const FV eps2 = p[kEps] * p[kEps];
  const FV rho0 = p[kRho0];
  const FV inv_rho = K<FV>(1.0f) / rho0;
  const int M = static_cast<int>(cfg.n_moving);
  int top = 0;  // the largest count of the lanes
  for (int l = 0; l < kL; ++l) top = L.count[l] > top ? L.count[l] : top;
  const IV all = IV{} - 1;
  FV m_static = K<FV>(kBig);
  Fold<FV> acc;
  for (int j = 0; j < top; ++j) {
    const IV on = (IV{} + j) < L.count;
    const FV g_r = SquareGap(L.base_r - L.cell_r[j]);
    const FV g_c = SquareGap(L.base_c - L.cell_c[j]);
    const FV a = g_r * g_r, b = g_c * g_c;
    const FV d2 = a + b;
    m_static = Sel(on, Min(m_static, d2), m_static);
    if (!cfg.nearest) {
      CellTerms(on, g_r, g_c, d2, rho0, inv_rho, eps2, &acc);
    } else {
      L.on[j] = on;
      L.g_r[j] = g_r;
      L.g_c[j] = g_c;
      L.d2[j] = d2;
    }
  }
  IV h = L.hit0;
  FV cm = K<FV>(kInf);
  for (int m = 0; m < M; ++m) {
    const FV x_r = L.lf[kQR] - L.mov_r[m], x_c = L.lf[kQC] - L.mov_c[m];
    const FV g_r = SquareGap(x_r);
    const FV g_c = SquareGap(x_c);
    const FV a = g_r * g_r, b = g_c * g_c;
    const FV d2 = a + b;
    cm = Min(cm, Sqrt(d2));
    h = Or(h, And(Abs(x_r) <= K<FV>(0.5f), Abs(x_c) <= K<FV>(0.5f)));
    if (!cfg.nearest) {
      CellTerms(all, g_r, g_c, d2, rho0, inv_rho, eps2, &acc);
    } else {
      const int j = top + m;
      L.on[j] = all;
      L.g_r[j] = g_r;
      L.g_c[j] = g_c;
      L.d2[j] = d2;
    }
  }
  FV a_r, a_c, b;
  if (!cfg.nearest) {
    a_r = acc.a_r;
    a_c = acc.a_c;
    b = acc.b;
  } else {
    Nearest(top, L.on, L.g_r, L.g_c, L.d2, rho0, inv_rho, eps2, &a_r, &a_c, &b);
    if (M) {
      FV n_r, n_c, n_b;
      Nearest(M, L.on + top, L.g_r + top, L.g_c + top, L.d2 + top, rho0, inv_rho, eps2, &n_r, &n_c, &n_b);
      a_r = a_r + n_r;
      a_c = a_c + n_c;
      b = b + n_b;
    }
  }
  *clr_s = Min(Sqrt(m_static), K<FV>(cfg.rho0_max));
  *clr_m = cm;
  *hit = h;
  ForceTail(cfg, L.gains, L.lf[kQR], L.lf[kQC], a_r, a_c, b, cfg.use_traj, L.tp_r, L.tp_c, L.final, f_r, f_c);
}

// Fills lane l with the next valid problem of the call, if any is left (invalid ones are
// finished on the way). Returns whether the lane holds a problem.
inline bool Fill(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, int64_t* next, Lanes& L,
                 int l) {
  Run& run = L.run[l];
  L.listed[l] = nullptr;  // a new problem: a new list
  while (run.n < 0) {
    const int64_t k = __atomic_fetch_add(next, 1, __ATOMIC_RELAXED);
    if (k >= n) return false;
    Start(cfg, in, out, k, run);
  }
  L.gains.goal_r[l] = run.pb.goal_r;
  L.gains.goal_c[l] = run.pb.goal_c;
  for (int i = 0; i < kNP; ++i) L.gains.p[i][l] = run.pb.p[i];
  for (int k = 0; k < kNF; ++k) L.lf[k][l] = run.f[k];
  for (int k = 0; k < kNI; ++k) L.li[k][l] = run.iv[k];
  L.dt[l] = run.dt;
  L.stall_dist[l] = run.stall_dist;
  L.active[l] = -1;
  return true;
}

// Lane l's problem ends at this step with `status`: its rows go back to its Run, which is
// finished (its results and its recorded tail written).
inline void End(const Config& cfg, const Outputs& out, Lanes& L, int l, int32_t status) {
  Run& run = L.run[l];
  for (int k = 0; k < kNF; ++k) run.f[k] = L.lf[k][l];
  for (int k = 0; k < kNI; ++k) run.iv[k] = L.li[k][l];
  run.iv[kDone] = 1;
  run.iv[kStatus] = status;
  L.active[l] = 0;
  Finish(cfg, out, run);
}

}  // namespace

bool jaxplan_apf::JAXPLAN_APF_RUN(const Config& cfg, const Inputs& in, const Outputs& out, int64_t n, int64_t* next,
                                  float* ring) {
  if (n <= 0) return true;
  Lanes* lanes = new Lanes;  // ~70 kB (8 lanes) or ~140 kB (16): off the stack
  Lanes& L = *lanes;
  for (int64_t s = 0; s < cfg.n_cells; ++s) {
    L.off_r[s] = static_cast<float>(in.cells[2 * s]);
    L.off_c[s] = static_cast<float>(in.cells[2 * s + 1]);
  }
  for (int l = 0; l < kL; ++l) {
    L.listed[l] = L.words[l] = nullptr;
    L.count[l] = 0;
    L.run[l].n = -1;
    L.run[l].ring = ring ? ring + 2 * cfg.stall_window * l : nullptr;
  }
  for (int i = 0; i < kNP; ++i) L.gains.p[i] = K<FV>(1.0f);  // idle lanes: harmless numbers
  L.gains.goal_r = L.gains.goal_c = K<FV>(0.0f);
  for (int j = 0; j < kMaxWindowCells; ++j) L.cell_r[j] = L.cell_c[j] = K<FV>(0.0f);
  for (int m = 0; m < kMaxMoving; ++m) L.mov_r[m] = L.mov_c[m] = K<FV>(0.0f);
  for (int k = 0; k < kNF; ++k) L.lf[k] = K<FV>(0.0f);
  for (int k = 0; k < kNI; ++k) L.li[k] = IV{};
  L.active = IV{};
  L.dt = L.stall_dist = K<FV>(0.0f);
  L.base_r = L.base_c = L.tp_r = L.tp_c = K<FV>(0.0f);
  const int32_t kMaxI = 2147483647;
  const IV cap = IV{} + static_cast<int32_t>(cfg.max_steps < kMaxI ? cfg.max_steps : kMaxI);
  const IV win = IV{} + static_cast<int32_t>(cfg.stall_window < kMaxI ? cfg.stall_window : kMaxI);
  const FV turn_tol = K<FV>(cfg.turn_tol);
  FV back_r = K<FV>(0.0f), back_c = back_r;
  bool more = true;  // problems may be left to claim
  for (;;) {
    int live = 0;
    for (int l = 0; l < kL; ++l) {
      if (L.run[l].n < 0 && more) more = Fill(cfg, in, out, n, next, L, l);
      live += L.run[l].n >= 0 ? 1 : 0;
    }
    if (live == 0) break;
    Cells(cfg, L);
    for (int l = 0; l < kL; ++l) Gather(cfg, in, L, l);
    for (int l = 0; l < kL; ++l) ListCells(cfg, L, l);
    FV f_r, f_c, clr_s, clr_m;
    IV hit;
    ForceLanes(cfg, L, &f_r, &f_c, &clr_s, &clr_m, &hit);
    // the checks of EndChecks (apf_model.h), in vectors: goal, stall ring, cap
    FV* lf = L.lf;
    IV* li = L.li;
    const FV q_r = lf[kQR], q_c = lf[kQC];
    const IV steps = li[kSteps];
    const IV act = L.active;
    const IV reached = Norm(q_r - L.gains.goal_r, q_c - L.gains.goal_c) <= L.gains.p[kGoalTol];
    for (int l = 0; l < kL; ++l) {
      Run& run = L.run[l];
      if (run.n < 0) continue;
      float* back = run.ring + 2 * run.ring_at;
      back_r[l] = back[0];
      back_c[l] = back[1];
      back[0] = q_r[l];
      back[1] = q_c[l];
      run.ring_at = run.ring_at + 1 == cfg.stall_window ? 0 : run.ring_at + 1;
    }
    const FV disp = Norm(q_r - back_r, q_c - back_c);
    const IV stalled = And(steps >= win, disp < L.stall_dist);
    const IV end = And(act, Or(Or(hit, reached), Or(stalled, steps >= cap)));
    lf[kClrS] = Sel(act, Min(lf[kClrS], clr_s), lf[kClrS]);
    lf[kClrM] = Sel(act, Min(lf[kClrM], clr_m), lf[kClrM]);
    li[kSub] = act ? L.sub : li[kSub];
    for (int l = 0; l < kL; ++l) {
      if (!act[l]) continue;
      RecordRow(cfg, L.run[l], q_r[l], q_c[l], end[l] != 0);
      if (end[l]) End(cfg, out, L, l, hit[l] ? kCollision : reached[l] ? kOk : stalled[l] ? kStalled : kOutOfSteps);
    }
    // the lanes that go on move (Step of apf.cc, in vectors)
    const IV going = And(act, Not(end));
    const IV has_head = li[kHasHead] == 1;
    const Move<FV> mv = MoveStep(L.gains.p[kStepApf], f_r, f_c, q_r, q_c, lf[kPrevR], lf[kPrevC], lf[kHeadR],
                                 lf[kHeadC], has_head, steps >= 1);
    const IV turned = And(going, mv.moved);
    lf[kQR] = Sel(going, mv.q1_r, q_r);
    lf[kQC] = Sel(going, mv.q1_c, q_c);
    lf[kT] = Sel(going, lf[kT] + L.dt, lf[kT]);
    lf[kLength] = Sel(going, lf[kLength] + mv.seg, lf[kLength]);
    lf[kTurn] = Sel(going, lf[kTurn] + mv.dth, lf[kTurn]);
    lf[kMaxCurv] = Sel(going, Max(lf[kMaxCurv], mv.curv), lf[kMaxCurv]);
    lf[kPrevR] = Sel(going, q_r, lf[kPrevR]);
    lf[kPrevC] = Sel(going, q_c, lf[kPrevC]);
    lf[kHeadR] = Sel(turned, mv.v_r, lf[kHeadR]);
    lf[kHeadC] = Sel(turned, mv.v_c, lf[kHeadC]);
    li[kSteps] = steps - going;  // a mask is -1
    li[kNTurns] = li[kNTurns] - And(going, mv.dth > turn_tol);
    li[kHasHead] = going ? (Or(has_head, mv.moved) & 1) : li[kHasHead];
  }
  delete lanes;
  return true;
}

#endif  // JAXPLAN_APF_LANES

#endif  // JAXPLAN_NATIVE_APF_LANES_H_
