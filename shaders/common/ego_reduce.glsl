// The deterministic workgroup reduction of the egomotion kernels: each invocation sums its own pixels
// (a fixed grid-stride order) into the 12 vec4 accumulators of ego.glsl, then the 64 per-invocation sums
// meet in a fixed binary tree in shared memory, and invocation k < 12 writes accumulator k of this
// workgroup's partial sum. The CPU adds the workgroups' partials in index order (ego::sum_partials), so a
// result is bit-repeatable on one device. Requires layout(local_size_x = 64) and a `partials` vec4
// buffer of groups * 12.
#ifndef MRNAV_EGO_REDUCE_GLSL
#define MRNAV_EGO_REDUCE_GLSL

const uint kEgoGroup = 64;
const uint kEgoVec4 = 12;
shared vec4 ego_shared[kEgoVec4 * kEgoGroup];

#define MRNAV_EGO_REDUCE_STORE(PARTIALS)                                                    \
  {                                                                                         \
    const uint t_ = gl_LocalInvocationID.x;                                                 \
    ego_shared[0 * kEgoGroup + t_] = s0;                                                    \
    ego_shared[1 * kEgoGroup + t_] = s1;                                                    \
    ego_shared[2 * kEgoGroup + t_] = s2;                                                    \
    ego_shared[3 * kEgoGroup + t_] = s3;                                                    \
    ego_shared[4 * kEgoGroup + t_] = s4;                                                    \
    ego_shared[5 * kEgoGroup + t_] = s5;                                                    \
    ego_shared[6 * kEgoGroup + t_] = s6;                                                    \
    ego_shared[7 * kEgoGroup + t_] = s7;                                                    \
    ego_shared[8 * kEgoGroup + t_] = s8;                                                    \
    ego_shared[9 * kEgoGroup + t_] = s9;                                                    \
    ego_shared[10 * kEgoGroup + t_] = s10;                                                  \
    ego_shared[11 * kEgoGroup + t_] = s11;                                                  \
    memoryBarrierShared();                                                                  \
    barrier();                                                                              \
    for (uint s_ = kEgoGroup / 2; s_ > 0; s_ >>= 1) {                                       \
      /* invocation t_ < 12 * s_ adds one accumulator of one pair: (slot, lane) = (t_ / s_, t_ % s_) */ \
      for (uint q_ = t_; q_ < kEgoVec4 * s_; q_ += kEgoGroup) {                             \
        const uint k_ = q_ / s_, l_ = q_ % s_;                                              \
        ego_shared[k_ * kEgoGroup + l_] += ego_shared[k_ * kEgoGroup + l_ + s_];            \
      }                                                                                     \
      memoryBarrierShared();                                                                \
      barrier();                                                                            \
    }                                                                                       \
    if (t_ < kEgoVec4) PARTIALS[gl_WorkGroupID.x * kEgoVec4 + t_] = ego_shared[t_ * kEgoGroup]; \
  }

#endif
