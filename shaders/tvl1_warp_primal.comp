#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// The start of a warp in a fixed schedule (no stopping rule), in one dispatch: the warp terms of
// tvl1_warp.comp (stored for the later steps of the warp) and, with them still in registers, the first
// primal step of tvl1_primal.comp, in place on u. Both read u only at the pixel, and p is not written:
// race-free, and the same values as the two kernels (the terms round-trip through rgba32f exactly).
// One dispatch, one barrier and the primal's reload of u and the terms saved per warp.
// Specialization constants 3 (bicubic) and 4 (border mask) as in tvl1_warp.comp. Texel buffers
// (gpu/kernel.hpp). Layout: u = (u1, u2), p = (p11, p12, p21, p22), terms = (I1wx, I1wy, rho_c, 0).
// CPU reference: vision::ref::tvl1_warp_terms then vision::ref::tvl1_primal (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;
layout(constant_id = 4) const bool kBorderMask = true;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer i0;
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer i1;
layout(set = 0, binding = 2, rg32f) uniform restrict imageBuffer u;
layout(set = 0, binding = 3, rgba32f) uniform readonly restrict imageBuffer p;
layout(set = 0, binding = 4, rgba32f) uniform writeonly restrict imageBuffer terms;
layout(push_constant) uniform Push {
  int width;
  int height;
  float lt;     // lambda * theta
  float theta;
} pc;

#include "tvl1_warp.glsl"

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  const int i = q.y * w + q.x;
  const vec2 a = imageLoad(u, i).xy;
  const vec4 t = tvl1_warp_terms(q, i, a, w, h);
  imageStore(terms, i, t);
  const vec4 pi = imageLoad(p, i);
  vec2 div = vec2(0.0);  // (div p1, div p2), in tvl1_primal.comp's order
  if (q.x < w - 1) div += pi.xz;
  if (q.x > 0) div -= imageLoad(p, i - 1).xz;
  if (q.y < h - 1) div += pi.yw;
  if (q.y > 0) div -= imageLoad(p, i - w).yw;
  imageStore(u, i, vec4(tvl1_primal_u(a, t, div, pc.lt, pc.theta), 0.0, 0.0));
}
