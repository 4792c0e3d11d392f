#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_median.glsl"
// Median filter of the flow, each component over a (2r+1) x (2r+1) window (r = specialization constant
// 3, 1 or 2), taps clamped to the image, as OpenCV's TV-L1 applies between warps. Both components go
// through one selection network at once (vec2 min/max are per component). Packed u = (u1, u2).
// The loads are written out with constant indices so that the window lives in registers.
// CPU reference: vision::ref::median.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, rg32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;
  int height;
} pc;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  if (q.x >= w || q.y >= h) return;
  // Clamped column and row offsets of the window.
  const int xm2 = clamp(q.x - 2, 0, w - 1), xm1 = clamp(q.x - 1, 0, w - 1), x0 = q.x;
  const int xp1 = min(q.x + 1, w - 1), xp2 = min(q.x + 2, w - 1);
  const int ym2 = clamp(q.y - 2, 0, h - 1) * w, ym1 = clamp(q.y - 1, 0, h - 1) * w, y0 = q.y * w;
  const int yp1 = min(q.y + 1, h - 1) * w, yp2 = min(q.y + 2, h - 1) * w;
  if (kRadius == 1) {
    vec2 v[9];
    v[0] = imageLoad(src, ym1 + xm1).xy, v[1] = imageLoad(src, ym1 + x0).xy, v[2] = imageLoad(src, ym1 + xp1).xy;
    v[3] = imageLoad(src, y0 + xm1).xy, v[4] = imageLoad(src, y0 + x0).xy, v[5] = imageLoad(src, y0 + xp1).xy;
    v[6] = imageLoad(src, yp1 + xm1).xy, v[7] = imageLoad(src, yp1 + x0).xy, v[8] = imageLoad(src, yp1 + xp1).xy;
    MEDIAN9_NETWORK
    imageStore(dst, y0 + x0, vec4(MEDIAN9_RESULT, 0.0, 0.0));
  } else {
    vec2 v[25];
    v[0] = imageLoad(src, ym2 + xm2).xy, v[1] = imageLoad(src, ym2 + xm1).xy, v[2] = imageLoad(src, ym2 + x0).xy, v[3] = imageLoad(src, ym2 + xp1).xy, v[4] = imageLoad(src, ym2 + xp2).xy;
    v[5] = imageLoad(src, ym1 + xm2).xy, v[6] = imageLoad(src, ym1 + xm1).xy, v[7] = imageLoad(src, ym1 + x0).xy, v[8] = imageLoad(src, ym1 + xp1).xy, v[9] = imageLoad(src, ym1 + xp2).xy;
    v[10] = imageLoad(src, y0 + xm2).xy, v[11] = imageLoad(src, y0 + xm1).xy, v[12] = imageLoad(src, y0 + x0).xy, v[13] = imageLoad(src, y0 + xp1).xy, v[14] = imageLoad(src, y0 + xp2).xy;
    v[15] = imageLoad(src, yp1 + xm2).xy, v[16] = imageLoad(src, yp1 + xm1).xy, v[17] = imageLoad(src, yp1 + x0).xy, v[18] = imageLoad(src, yp1 + xp1).xy;
    v[19] = imageLoad(src, yp1 + xp2).xy;
    v[20] = imageLoad(src, yp2 + xm2).xy, v[21] = imageLoad(src, yp2 + xm1).xy, v[22] = imageLoad(src, yp2 + x0).xy, v[23] = imageLoad(src, yp2 + xp1).xy;
    v[24] = imageLoad(src, yp2 + xp2).xy;
    MEDIAN25_NETWORK
    imageStore(dst, y0 + x0, vec4(MEDIAN25_RESULT, 0.0, 0.0));
  }
}
