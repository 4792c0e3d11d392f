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

layout(set = 0, binding = 0) readonly buffer Src { vec2 src[]; };
layout(set = 0, binding = 1) writeonly buffer Dst { vec2 dst[]; };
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
    v[0] = src[ym1 + xm1], v[1] = src[ym1 + x0], v[2] = src[ym1 + xp1];
    v[3] = src[y0 + xm1], v[4] = src[y0 + x0], v[5] = src[y0 + xp1];
    v[6] = src[yp1 + xm1], v[7] = src[yp1 + x0], v[8] = src[yp1 + xp1];
    MEDIAN9_NETWORK
    dst[y0 + x0] = MEDIAN9_RESULT;
  } else {
    vec2 v[25];
    v[0] = src[ym2 + xm2], v[1] = src[ym2 + xm1], v[2] = src[ym2 + x0], v[3] = src[ym2 + xp1], v[4] = src[ym2 + xp2];
    v[5] = src[ym1 + xm2], v[6] = src[ym1 + xm1], v[7] = src[ym1 + x0], v[8] = src[ym1 + xp1], v[9] = src[ym1 + xp2];
    v[10] = src[y0 + xm2], v[11] = src[y0 + xm1], v[12] = src[y0 + x0], v[13] = src[y0 + xp1], v[14] = src[y0 + xp2];
    v[15] = src[yp1 + xm2], v[16] = src[yp1 + xm1], v[17] = src[yp1 + x0], v[18] = src[yp1 + xp1];
    v[19] = src[yp1 + xp2];
    v[20] = src[yp2 + xm2], v[21] = src[yp2 + xm1], v[22] = src[yp2 + x0], v[23] = src[yp2 + xp1];
    v[24] = src[yp2 + xp2];
    MEDIAN25_NETWORK
    dst[y0 + x0] = MEDIAN25_RESULT;
  }
}
