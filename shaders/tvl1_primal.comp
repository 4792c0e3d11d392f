#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tvl1_steps.glsl"
// TV-L1 primal step (Zach, Pock, Bischof 2007; IPOL tvl1flow_lib.c, Sanchez et al. 2013), one pixel per
// invocation, in place on u:
//   rho = rho_c + g . u                          (the data residual linearised at this warp's flow)
//   v   = u + l g   if rho < -l |g|^2,   u - l g   if rho > l |g|^2,   u - rho g / |g|^2 otherwise
//         (g = (I1wx, I1wy), l = lambda theta; no step where |g|^2 < 1e-10)
//   u   = v + theta div p                    (div: adjoint of tvl1_dual's forward differences)
// With specialization constant 3 (kCheck) each subgroup also writes the sum of |u_new - u_old|^2 over its
// pixels to partials[workgroup index * kSlots + subgroup id], for the stopping rule (tvl1_gate.comp sums
// them). A constant, not a push-constant flag: on lavapipe a store costs a per-lane loop even in a branch
// that no lane takes, so a flag would slow the steps that do not check.
// A subgroup reduction needs no barrier: on a CPU device (lavapipe) a barrier or shared memory makes the
// whole shader run as coroutines, slower even on steps that do not check. kSlots = invocations / 4
// holds every subgroup of size >= 4; slots of absent subgroups stay 0 (zeroed at setup).
// Only u at this pixel is read and written, so the in-place update is race-free.
// Layout (packed: on a CPU device every loaded word costs, and fewer streams cost less), texel buffers
// (imageBuffer, see gpu/kernel.hpp) but for the partial sums:
//   u = (u1, u2), p = (p11, p12, p21, p22), terms = (I1wx, I1wy, rho_c, 0).
// CPU reference: vision::ref::tvl1_primal (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kCheck = false;

layout(set = 0, binding = 0, rg32f) uniform restrict imageBuffer u;
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer p;
layout(set = 0, binding = 2, rgba32f) uniform readonly restrict imageBuffer terms;
layout(set = 0, binding = 3) writeonly buffer Partials { float partials[]; };
layout(push_constant) uniform Push {
  int width;
  int height;
  float lt;     // lambda * theta
  float theta;
} pc;

const uint kSlots = gl_WorkGroupSize.x * gl_WorkGroupSize.y * gl_WorkGroupSize.z / 4;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  float change = 0.0;
  if (q.x < w && q.y < h) {
    const int i = q.y * w + q.x;
    const vec4 pi = imageLoad(p, i);
    vec2 div = vec2(0.0);  // (div p1, div p2)
    if (q.x < w - 1) div += pi.xz;
    if (q.x > 0) div -= imageLoad(p, i - 1).xz;
    if (q.y < h - 1) div += pi.yw;
    if (q.y > 0) div -= imageLoad(p, i - w).yw;
    const vec2 a = imageLoad(u, i).xy;
    const vec2 b = tvl1_primal_u(a, imageLoad(terms, i), div, pc.lt, pc.theta);
    imageStore(u, i, vec4(b, 0.0, 0.0));
    change = (b.x - a.x) * (b.x - a.x) + (b.y - a.y) * (b.y - a.y);
  }
  if (kCheck) {
    const float sum = subgroupAdd(change);
    if (subgroupElect())
      partials[(gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * kSlots + gl_SubgroupID] = sum;
  }
}
