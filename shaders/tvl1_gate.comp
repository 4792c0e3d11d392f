#version 450
#extension GL_GOOGLE_include_directive : require
// The TV-L1 stopping rule on the GPU, without a host round trip: the inner iterations of a warp are
// recorded as indirect dispatches whose group counts live in args[]; this one-workgroup kernel (1D, a
// power-of-two size) runs between chunks of them and
//   mode 0 (arm):   sets args = {groups_x, groups_y, 1} and counters[counter] = 0 at the start of a warp;
//   mode 1 (check): if the chunk just recorded ran (args non-zero), adds its steps to counters[counter]
//                   and sums the partial sums of squared change that tvl1_primal.comp wrote in its last
//                   step; when sum <= threshold (epsilon^2 * pixels) zeroes args, so every later
//                   dispatch of this warp is empty;
//   mode 2 (count): as mode 1 without the test (after the warp's last chunk).
// The CPU reference applies the same rule at the same steps (vision::ref::tvl1_flow).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0) readonly buffer Partials { float partials[]; };
layout(set = 0, binding = 1) buffer Args { uint args[]; };
layout(set = 0, binding = 2) buffer Counters { uint counters[]; };
layout(push_constant) uniform Push {
  int mode;
  int count;        // partial sums to add
  float threshold;
  uint args_offset; // in uints
  uint groups_x;
  uint groups_y;
  uint counter;
  uint steps;       // iterations in the chunk just recorded
} pc;

const uint kInvocations = gl_WorkGroupSize.x;
shared float s_sum[kInvocations];

void main() {
  const uint l = gl_LocalInvocationIndex;
  if (pc.mode == 0) {
    if (l == 0) {
      args[pc.args_offset] = pc.groups_x;
      args[pc.args_offset + 1] = pc.groups_y;
      args[pc.args_offset + 2] = 1u;
      counters[pc.counter] = 0u;
    }
    return;
  }
  // Every invocation reads the same word before any is written (the write follows the barriers below).
  const bool ran = args[pc.args_offset] != 0u;
  if (!ran) return;
  float sum = 0.0;
  if (pc.mode == 1)
    for (int k = int(l); k < pc.count; k += int(kInvocations)) sum += partials[k];
  s_sum[l] = sum;
  barrier();
  for (uint s = kInvocations / 2; s > 0; s /= 2) {
    if (l < s) s_sum[l] += s_sum[l + s];
    barrier();
  }
  if (l != 0) return;
  counters[pc.counter] += pc.steps;
  if (pc.mode == 1 && s_sum[0] <= pc.threshold) {
    args[pc.args_offset] = 0u;
    args[pc.args_offset + 1] = 0u;
    args[pc.args_offset + 2] = 0u;
  }
}
