// Concave-pocket closing (jaxplan.grid.close_concave) as an XLA FFI handler (CPU), batched
// over maps.
//
// The mask is that of the JAX closing, bit for bit. Per sweep, four peeling passes in the
// JAX order: runs closed below, above, right, left. A pass looks at the lines of the map (rows
// for below / above, columns for right / left) and, on each line, at every maximal run of
// free cells whose two end cells are obstacles inside the map (not the border) and whose
// length is at most max_pocket. The run is filled when, over the window from one end cell to
// the other,
//   * the line on its closed side exists (inside the map) and is all obstacle,
//   * the free cells of the line on its open side form at most one contiguous segment (a line
//     outside the map has none),
//   * neither the start nor the goal lies in the window.
// Every run of a pass is judged on the map as it was when the pass began (its fills are
// applied after the pass), as the JAX pass computes its mask from one snapshot. Sweeps repeat
// until one fills nothing, at most max(1, max_sweeps) of them (max_sweeps < 0: H + W), as
// the JAX while loop does; a map that is done stops, while under vmap the JAX loop runs until
// the slowest map of the batch is done (the extra sweeps change nothing there).
//
// Batching: every input has the same number R of leading batch axes (the unbatched call
// R = 0), each either the output's size or 1 (broadcast): what
// jax.ffi.ffi_call(..., vmap_method="expand_dims") produces under nested vmap. Maps are spread
// over the lane pool (pool.h); each thread keeps its list of pending fills across maps.

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "broadcast.h"
#include "pool.h"
#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

// A run to fill: its first cell and its length (cells along the pass's line direction).
struct Fill {
  int64_t first;
  int64_t length;
};

// The lines of one peeling pass over an H x W map held row-major in `o` (1 = obstacle).
// Line L's cell at position p is o[L * line_step + p * along], positions 0 .. len - 1; the
// closed side of line L is line L + side, its open side line L - side (side = +1 or -1).
struct Pass {
  int64_t lines, len, line_step, along, side;
};

struct Protected {
  int64_t row[2], col[2];
};

// Appends to `fills` the runs that the pass fills (judged on `o` as it is).
void PeelPass(const uint8_t* o, const Pass& ps, int32_t max_pocket, const Protected& prot,
              bool rows, std::vector<Fill>& fills) {
  const int64_t n = ps.len;
  for (int64_t line = 0; line < ps.lines; ++line) {
    const int64_t closed = line + ps.side, open = line - ps.side;
    if (closed < 0 || closed >= ps.lines) continue;  // the border is never a closed side
    const uint8_t* cur = o + line * ps.line_step;
    const uint8_t* cl = o + closed * ps.line_step;
    const uint8_t* op = (open >= 0 && open < ps.lines) ? o + open * ps.line_step : nullptr;
    const int64_t a = ps.along;
    // the protected cells on this line, as positions (-2: none; never inside a window)
    int64_t pp[2];
    for (int k = 0; k < 2; ++k) {
      const int64_t on_line = rows ? prot.row[k] : prot.col[k];
      pp[k] = on_line == line ? (rows ? prot.col[k] : prot.row[k]) : -2;
    }
    int64_t p = 0;
    while (p < n) {
      if (cur[p * a]) {
        ++p;
        continue;
      }
      const int64_t first = p;
      while (p < n && !cur[p * a]) ++p;
      const int64_t last = p - 1;  // the run is first .. last; its end cells first - 1, last + 1
      const int64_t lo = first - 1, hi = last + 1;
      if (lo < 0 || hi > n - 1) continue;  // an end at the map border
      if (last - first + 1 > static_cast<int64_t>(max_pocket)) continue;
      bool ok = true;
      for (int k = 0; k < 2 && ok; ++k) ok = !(pp[k] >= lo && pp[k] <= hi);
      for (int64_t q = lo; q <= hi && ok; ++q) ok = cl[q * a] != 0;
      if (!ok) continue;
      if (op != nullptr) {
        int segments = 0;
        bool prev_free = false;
        for (int64_t q = lo; q <= hi; ++q) {
          const bool f = op[q * a] == 0;
          segments += f && !prev_free;
          prev_free = f;
        }
        if (segments > 1) continue;
      }
      fills.push_back(Fill{first * a + line * ps.line_step, last - first + 1});
    }
  }
}

// Closes one map in place (`o`: H x W, 1 = obstacle); returns the sweeps it ran.
int64_t CloseMap(uint8_t* o, int64_t h, int64_t w, int32_t max_pocket, int64_t cap, const Protected& prot,
                 std::vector<Fill>& fills) {
  const Pass passes[4] = {
      {h, w, w, 1, +1},  // runs on rows, closed below
      {h, w, w, 1, -1},  // closed above
      {w, h, 1, w, +1},  // runs on columns, closed right
      {w, h, 1, w, -1},  // closed left
  };
  int64_t sweeps = 0;
  bool changed = true;
  while (changed && (sweeps == 0 || sweeps < cap)) {
    changed = false;
    for (int k = 0; k < 4; ++k) {
      fills.clear();
      PeelPass(o, passes[k], max_pocket, prot, k < 2, fills);
      for (const Fill& f : fills) {
        const int64_t step = passes[k].along;
        for (int64_t i = 0; i < f.length; ++i) o[f.first + i * step] = 1;
      }
      changed = changed || !fills.empty();
    }
    ++sweeps;
  }
  return sweeps;
}

using jaxplan_native::Broadcast;
using jaxplan_native::Offset;

ffi::Error CloseImpl(ffi::AnyBuffer occ, ffi::Buffer<ffi::S32> start, ffi::Buffer<ffi::S32> goal,
                     ffi::Buffer<ffi::S32> max_pocket, int64_t max_sweeps, ffi::ResultBuffer<ffi::PRED> out) {
  if (occ.element_type() != ffi::DataType::PRED && occ.element_type() != ffi::DataType::U8) {
    return ffi::Error::InvalidArgument("jaxplan native close: occ must be bool or uint8");
  }
  const auto odims = out->dimensions();
  if (odims.size() < 2) return ffi::Error::InvalidArgument("jaxplan native close: the output must be (..., H, W)");
  const size_t r = odims.size() - 2;
  const std::vector<int64_t> batch(odims.begin(), odims.begin() + r);
  const int64_t h = odims[r], w = odims[r + 1], cells = h * w;
  const auto idims = occ.dimensions();
  if (idims.size() != r + 2 || idims[r] != h || idims[r + 1] != w) {
    return ffi::Error::InvalidArgument("jaxplan native close: occ and the output differ in shape");
  }
  const auto sdims = start.dimensions(), gdims = goal.dimensions();
  if (sdims.size() != r + 1 || sdims[r] != 2 || gdims.size() != r + 1 || gdims[r] != 2) {
    return ffi::Error::InvalidArgument("jaxplan native close: start and goal must be (..., 2)");
  }
  Broadcast b_occ, b_start, b_goal, b_pocket;
  const std::vector<int64_t> none, two{2}, map{h, w};
  ffi::Error e = jaxplan_native::MakeBroadcast("close", "occ", idims, r + 2, batch, map, &b_occ);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("close", "start", sdims, r + 1, batch, two, &b_start);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("close", "goal", gdims, r + 1, batch, two, &b_goal);
  if (e.failure()) return e;
  e = jaxplan_native::MakeBroadcast("close", "max_pocket", max_pocket.dimensions(), r, batch, none, &b_pocket);
  if (e.failure()) return e;
  const int64_t lanes = jaxplan_native::Lanes(batch);
  if (lanes == 0 || cells == 0) return ffi::Error::Success();
  const int64_t cap = max_sweeps < 0 ? h + w : max_sweeps;

  const uint8_t* occ_data = static_cast<const uint8_t*>(occ.untyped_data());  // bool is one byte
  const int32_t* start_data = start.typed_data();
  const int32_t* goal_data = goal.typed_data();
  const int32_t* pocket_data = max_pocket.typed_data();
  uint8_t* out_data = reinterpret_cast<uint8_t*>(out->typed_data());
  const int64_t grain = std::max<int64_t>(1, std::min<int64_t>(64, 4096 / cells));
  const std::string err = jaxplan_native::RunLanes(
      "close", lanes, grain, jaxplan_native::NumThreads(lanes, lanes * cells), [&](int64_t i) {
        std::vector<Fill>& fills = jaxplan_native::ThreadScratch<std::vector<Fill>>();  // kept across maps and calls
        const uint8_t* src = occ_data + Offset(b_occ, batch, i);
        uint8_t* o = out_data + i * cells;
        for (int64_t c = 0; c < cells; ++c) o[c] = src[c] != 0;
        const int32_t* s = start_data + Offset(b_start, batch, i);
        const int32_t* g = goal_data + Offset(b_goal, batch, i);
        const Protected prot{{s[0], g[0]}, {s[1], g[1]}};
        CloseMap(o, h, w, pocket_data[Offset(b_pocket, batch, i)], cap, prot, fills);
      });
  if (!err.empty()) return ffi::Error(ffi::ErrorCode::kResourceExhausted, err);
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxplanClose, CloseImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::AnyBuffer>()         // occ (..., H, W) bool / uint8
                                  .Arg<ffi::Buffer<ffi::S32>>()  // start (..., 2)
                                  .Arg<ffi::Buffer<ffi::S32>>()  // goal (..., 2)
                                  .Arg<ffi::Buffer<ffi::S32>>()  // max_pocket (...)
                                  .Attr<int64_t>("max_sweeps")   // < 0: H + W
                                  .Ret<ffi::Buffer<ffi::PRED>>());  // the closed map (..., H, W)
