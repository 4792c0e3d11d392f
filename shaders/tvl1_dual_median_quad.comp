#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// tvl1_dual_median.comp (the last dual step of a warp and the median of its final u, in one dispatch;
// the same values, the same operations per pixel) for levels of even width, a 2x2 block per invocation
// as tvl1_median_quad.comp: the dual step's forward differences come from the median's window, so the
// block loads u in 3 texels per window row (12 for 4 pixels at radius 1, where one-pixel invocations
// load 4 x 12) and p 4 times. u and u_med are rgba32f views (one texel = (u1, u2) of two pixels); p is
// read as a texel buffer and written through a storage buffer, in place or into p_out, as in
// tvl1_dual_median.comp. CPU reference: vision::ref::tvl1_dual and vision::ref::median (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer u;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer p;
layout(set = 0, binding = 2) writeonly buffer POut { vec4 p_out[]; };  // p itself or another buffer
layout(set = 0, binding = 3, rgba32f) uniform writeonly restrict imageBuffer u_med;  // pixel pairs
layout(push_constant) uniform Push {
  int width;  // even
  int height;
  float taut;  // tau / theta
} pc;

#define TVL1_MEDIAN_PAIRS u
#include "tvl1_median.glsl"

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height, row = w / 2;  // texels per row
  const int tx = g.x, x0 = 2 * tx, y0 = 2 * g.y;
  if (x0 >= w || y0 >= h) return;
  vec2 c[6][6], m[2][2];
  tvl1_median_window(tx, y0, w, h, c);
  // The dual step of the block's pixels: u at (x0 + ox, y0 + oy) is c[kRadius + oy][2 + ox]; its right
  // and lower neighbours are in the window whenever they are in the image.
  for (int oy = 0; oy < 2; ++oy) {
    const int y = y0 + oy;
    if (y >= h) break;
    for (int ox = 0; ox < 2; ++ox) {
      const int x = x0 + ox, i = y * w + x;
      const vec2 a = c[kRadius + oy][2 + ox];
      vec2 dx = vec2(0.0), dy = vec2(0.0);  // forward differences of (u1, u2) along x and y
      if (x < w - 1) dx = c[kRadius + oy][3 + ox] - a;
      if (y < h - 1) dy = c[kRadius + oy + 1][2 + ox] - a;
      p_out[i] = tvl1_dual_p(imageLoad(p, i), dx, dy, pc.taut);
    }
  }
  tvl1_median_block(c, m);
  imageStore(u_med, y0 * row + tx, vec4(m[0][0], m[0][1]));
  if (y0 + 1 < h) imageStore(u_med, (y0 + 1) * row + tx, vec4(m[1][0], m[1][1]));
}
