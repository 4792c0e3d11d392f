#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// The end of a warp in a fixed schedule (no stopping rule), in one dispatch: the last dual step of
// tvl1_dual.comp from p into p_out and the median filter of the final u of tvl1_median.comp into u_med
// (radius = specialization constant 3, 1 or 2). Both only read u, which no step of the warp writes any
// more: the same values as the two kernels, one dispatch and one barrier fewer per warp.
// p is read as a texel buffer and written through a storage buffer, bound to the same memory (in
// place, as in tvl1_dual.comp: each invocation reads and writes only its own p) or to another buffer
// (the end of a ping-pong). Layout: u = (u1, u2), p = (p11, p12, p21, p22).
// CPU reference: vision::ref::tvl1_dual and vision::ref::median (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer u;
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer p;
layout(set = 0, binding = 2) writeonly buffer POut { vec4 p_out[]; };  // p itself or another buffer
layout(set = 0, binding = 3, rg32f) uniform writeonly restrict imageBuffer u_med;
layout(push_constant) uniform Push {
  int width;
  int height;
  float taut;  // tau / theta
} pc;

#define TVL1_MEDIAN_SRC u
#include "tvl1_median.glsl"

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
  imageStore(u_med, i, vec4(tvl1_median_at(q, w, h), 0.0, 0.0));
}
