// The 8-lane form of the rollout kernel: apf_lanes.h at eight lanes, AVX2 vectors of floats.
// This file alone is compiled with -mavx2 (never -mfma; -ffp-contract=off as everywhere), and
// apf.cc calls it only where the CPU reports AVX2 at run time. Without AVX2 at build time it
// holds a stub that says so.

#if defined(__AVX2__)
#define JAXPLAN_APF_LANES 8
#endif
#define JAXPLAN_APF_RUN RunLanes8

#include "apf_lanes.h"
