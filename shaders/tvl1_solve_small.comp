#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// All the inner iterations of one TV-L1 warp on a small pyramid level in a single workgroup (2D, a power
// of two in all): each iteration is tvl1_primal.comp then tvl1_dual.comp over the whole level (invocation
// (lx, ly) takes the pixels (lx + i sx, ly + j sy) for a workgroup of sx x sy), with a workgroup barrier
// after each half; every check_every
// iterations the sum of squared changes is reduced in shared memory and the loop ends once it is
// <= threshold (the stopping rule of tvl1_gate.comp, decided here without any dispatch). At the end
// counters[counter] = iterations run.
// Why: on coarse levels a dispatch costs more than the work in it (on lavapipe a dispatch's fixed cost
// exceeds the arithmetic of a 40x30 level), so one dispatch per warp beats two per iteration there.
// Layout: u = (u1, u2), p = (p11, p12, p21, p22), terms = (I1wx, I1wy, rho_c, 0).
// CPU reference: vision::ref::tvl1_primal and tvl1_dual in the loop of vision::ref::tvl1_flow.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

// u, p, terms: texel buffers (imageBuffer, gpu/kernel.hpp); u and p coherent: written and read by
// different invocations of the workgroup between barriers.
layout(set = 0, binding = 0, rg32f) uniform coherent restrict imageBuffer u;
layout(set = 0, binding = 1, rgba32f) uniform coherent restrict imageBuffer p;
layout(set = 0, binding = 2, rgba32f) uniform readonly restrict imageBuffer terms;
layout(set = 0, binding = 3) buffer Counters { uint counters[]; };
layout(push_constant) uniform Push {
  int width;
  int height;
  float lt;     // lambda * theta
  float theta;
  float taut;   // tau / theta
  int iterations;
  int check_every;  // 0: no stopping rule
  float threshold;  // epsilon^2 * pixels
  uint counter;
} pc;

const uint kInvocations = gl_WorkGroupSize.x * gl_WorkGroupSize.y * gl_WorkGroupSize.z;
shared float s_sum[kInvocations];

void main() {
  const int l = int(gl_LocalInvocationIndex);
  const ivec2 lq = ivec2(gl_LocalInvocationID.xy);
  const int sx = int(gl_WorkGroupSize.x), sy = int(gl_WorkGroupSize.y);  // scalars: valid spec-constant ops
  const int w = pc.width, h = pc.height;
  int it = 0;
  while (it < pc.iterations) {
    ++it;
    float change = 0.0;
    for (int y = lq.y; y < h; y += sy)
    for (int x = lq.x; x < w; x += sx) {
      const int i = y * w + x;
      const vec4 pi = imageLoad(p, i);
      vec2 div = vec2(0.0);
      if (x < w - 1) div += pi.xz;
      if (x > 0) div -= imageLoad(p, i - 1).xz;
      if (y < h - 1) div += pi.yw;
      if (y > 0) div -= imageLoad(p, i - w).yw;
      const vec2 a = imageLoad(u, i).xy;
      const vec2 b = tvl1_primal_u(a, imageLoad(terms, i), div, pc.lt, pc.theta);
      imageStore(u, i, vec4(b, 0.0, 0.0));
      change += (b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y);
    }
    // u written above, read at neighbouring pixels (other invocations) below
    memoryBarrierImage();
    barrier();
    for (int y = lq.y; y < h; y += sy)
    for (int x = lq.x; x < w; x += sx) {
      const int i = y * w + x;
      const vec2 a = imageLoad(u, i).xy;
      vec2 dx = vec2(0.0), dy = vec2(0.0);
      if (x < w - 1) dx = imageLoad(u, i + 1).xy - a;
      if (y < h - 1) dy = imageLoad(u, i + w).xy - a;
      imageStore(p, i, tvl1_dual_p(imageLoad(p, i), dx, dy, pc.taut));
    }
    // p written above, read at neighbouring pixels by the next primal half
    memoryBarrierImage();
    barrier();
    if (pc.check_every > 0 && it % pc.check_every == 0) {  // uniform
      s_sum[l] = change;
      barrier();
      for (uint s = kInvocations / 2; s > 0; s /= 2) {
        if (l < s) s_sum[l] += s_sum[l + s];
        barrier();
      }
      const bool stop = s_sum[0] <= pc.threshold;
      barrier();  // every invocation has read s_sum[0] before it is written again
      if (stop) break;  // uniform: all read the same sum
    }
  }
  if (l == 0) counters[pc.counter] = uint(it);
}
