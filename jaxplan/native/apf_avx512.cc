// The 16-lane form of the rollout kernel: apf_lanes.h at sixteen lanes, AVX-512 vectors of
// floats. This file alone is compiled with -mavx512f -mavx512dq -mavx512bw -mavx512vl (never
// -mfma; -ffp-contract=off as everywhere), and apf.cc calls it only where the CPU reports all
// four at run time. Without them at build time it holds a stub that says so.

#if defined(__AVX512F__) && defined(__AVX512DQ__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define JAXPLAN_APF_LANES 16
#endif
#define JAXPLAN_APF_RUN RunLanes16

#include "apf_lanes.h"
