#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// TV-L1 dual step (Chambolle's projection, as in IPOL tvl1flow_lib.c), one pixel per invocation, in
// place on p: for each flow component d,
//   grad u_d = forward differences (0 on the last column / row)
//   p_d <- (p_d + (tau/theta) grad u_d) / (1 + (tau/theta) |grad u_d|)
// Reads u at the pixel and its right and lower neighbours; writes p at the pixel only.
// Layout: u = (u1, u2), p = (p11, p12, p21, p22) (see tvl1_primal.comp). Reads through texel buffers
// (imageBuffer: on lavapipe cheaper than indexed storage-buffer reads; gpu/kernel.hpp says why);
// p is written through a storage buffer (binding 2) bound to the same memory, or to another buffer (the
// end of a ping-pong of fused steps): on lavapipe a 4-float storage-buffer store is cheaper than a
// 4-channel texel store. Each invocation reads and writes only its own p, so the two
// views of one buffer need no ordering (and are not `restrict`).
// CPU reference: vision::ref::tvl1_dual (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer u;
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer p;
layout(set = 0, binding = 2) writeonly buffer POut { vec4 p_out[]; };  // p itself or another buffer
layout(push_constant) uniform Push {
  int width;
  int height;
  float taut;  // tau / theta
} pc;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  const int i = q.y * w + q.x;
  const vec2 a = imageLoad(u, i).xy;
  vec2 dx = vec2(0.0), dy = vec2(0.0);  // forward differences of (u1, u2) along x and y
  if (q.x < w - 1) dx = imageLoad(u, i + 1).xy - a;
  if (q.y < h - 1) dy = imageLoad(u, i + w).xy - a;
  p_out[i] = tvl1_dual_p(imageLoad(p, i), dx, dy, pc.taut);
}
