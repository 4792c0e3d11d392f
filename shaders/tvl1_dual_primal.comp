#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// One TV-L1 dual step followed by the next primal step, in one dispatch, for the fixed schedules (no
// stopping rule): from (u_k, p_{k-1}) in (u_in, p_in) to (u_{k+1}, p_k) in (u_out, p_out), ping-pong
// buffers. The primal step at a pixel needs the new p only at the pixel and at its left and upper
// neighbours (div p, tvl1_primal.comp), so each invocation computes those three duals itself
// (tvl1_dual.comp's forward differences need u at their right and lower neighbours: 7 u loads in
// all) and keeps only its own. On lavapipe this is 11 loads against 9 for the two plain kernels, but
// one invocation overhead, one dispatch and one barrier instead of two (each dispatch there pays a
// thread hand-off before any work): what limits the small levels of a video frame.
// p_out is a storage buffer (a 4-channel storage-buffer store is cheaper than a texel one on
// lavapipe, see tvl1_dual.comp); the rest are texel buffers (gpu/kernel.hpp).
// CPU reference: vision::ref::tvl1_dual then vision::ref::tvl1_primal (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer u_in;
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer p_in;
layout(set = 0, binding = 2, rgba32f) uniform readonly restrict imageBuffer terms;
layout(set = 0, binding = 3, rg32f) uniform writeonly restrict imageBuffer u_out;
layout(set = 0, binding = 4) writeonly restrict buffer POut { vec4 p_out[]; };
layout(push_constant) uniform Push {
  int width;
  int height;
  float lt;     // lambda * theta
  float theta;
  float taut;   // tau / theta
} pc;

vec2 U(int i) { return imageLoad(u_in, i).xy; }

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  const int i = q.y * w + q.x;
  const bool right = q.x < w - 1, down = q.y < h - 1;
  const vec2 a = U(i);
  // The new p here: forward differences to the right and lower neighbours (0 on the last column / row).
  const vec4 pc_new = tvl1_dual_p(imageLoad(p_in, i), right ? U(i + 1) - a : vec2(0.0),
                                  down ? U(i + w) - a : vec2(0.0), pc.taut);
  vec2 div = vec2(0.0);  // (div p1, div p2) of the new p, summed in tvl1_primal.comp's order
  if (right) div += pc_new.xz;
  if (q.x > 0) {  // the left neighbour's new p: its right neighbour is this pixel
    const vec2 l = U(i - 1);
    const vec4 pl = tvl1_dual_p(imageLoad(p_in, i - 1), a - l, down ? U(i - 1 + w) - l : vec2(0.0), pc.taut);
    div -= pl.xz;
  }
  if (down) div += pc_new.yw;
  if (q.y > 0) {  // the upper neighbour's new p: its lower neighbour is this pixel
    const vec2 t = U(i - w);
    const vec4 pt = tvl1_dual_p(imageLoad(p_in, i - w), right ? U(i - w + 1) - t : vec2(0.0), a - t, pc.taut);
    div -= pt.yw;
  }
  p_out[i] = pc_new;
  imageStore(u_out, i, vec4(tvl1_primal_u(a, imageLoad(terms, i), div, pc.lt, pc.theta), 0.0, 0.0));
}
