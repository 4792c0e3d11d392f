#version 450
#extension GL_GOOGLE_include_directive : require
// The median filter of tvl1_median.comp (the same selection networks, exactly the same values) for
// levels of even width, a 2x2 block of pixels per invocation, u read and written through rgba32f views
// (one texel = (u1, u2) of two pixels; an even width keeps every row on texel boundaries): the block's
// (2r + 2)^2 window comes in 3 texel loads per row, 18 loads for 4 pixels at r = 2 where one pixel per
// invocation loads 25. On lavapipe every load is a gather of its own.
// Taps clamped to the image, as tvl1_median.comp. CPU reference: vision::ref::median.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer src;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;  // even
  int height;
} pc;

#include "tvl1_median.glsl"

const int kRows = 2 * kRadius + 2;  // window rows of the block

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height, row = w / 2;  // texels per row
  const int x0 = 2 * g.x, y0 = 2 * g.y;
  if (x0 >= w || y0 >= h) return;
  const int tx = g.x;  // the texel of (x0, x0 + 1)
  const bool left = tx > 0, right = tx < row - 1;
  // c[j][k]: u at column x0 - 2 + k (k = 0 .. 5) of window row j (row y0 - kRadius + j, clamped);
  // columns past the image repeat its first or last pixel.
  vec2 c[kRows][6];
  for (int j = 0; j < kRows; ++j) {
    const int t = clamp(y0 - kRadius + j, 0, h - 1) * row + tx;
    const vec4 m = imageLoad(src, t);
    const vec4 l = left ? imageLoad(src, t - 1) : m.xyxy;
    const vec4 r = right ? imageLoad(src, t + 1) : m.zwzw;
    c[j][0] = l.xy, c[j][1] = l.zw, c[j][2] = m.xy, c[j][3] = m.zw, c[j][4] = r.xy, c[j][5] = r.zw;
  }
  vec2 out_[2][2];  // [row][column] of the block
  for (int oy = 0; oy < 2; ++oy)
    for (int ox = 0; ox < 2; ++ox) {
      if (kRadius == 1) {
        vec2 v[9];
        for (int j = 0; j < 3; ++j)
          for (int k = 0; k < 3; ++k) v[3 * j + k] = c[oy + j][1 + ox + k];
        MEDIAN9_NETWORK
        out_[oy][ox] = MEDIAN9_RESULT;
      } else {
        vec2 v[25];
        for (int j = 0; j < 5; ++j)
          for (int k = 0; k < 5; ++k) v[5 * j + k] = c[oy + j][ox + k];
        MEDIAN25_NETWORK
        out_[oy][ox] = MEDIAN25_RESULT;
      }
    }
  imageStore(dst, y0 * row + tx, vec4(out_[0][0], out_[0][1]));
  if (y0 + 1 < h) imageStore(dst, (y0 + 1) * row + tx, vec4(out_[1][0], out_[1][1]));
}
