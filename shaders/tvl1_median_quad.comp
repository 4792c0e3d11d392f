#version 450
#extension GL_GOOGLE_include_directive : require
// The median filter of tvl1_median.comp (the same selection networks, exactly the same values) for
// levels of even width, a 2x2 block of pixels per invocation, u read and written through rgba32f views
// (one texel = (u1, u2) of two pixels; an even width keeps every row on texel boundaries): the block's
// (2r + 2)^2 window comes in 3 texel loads per row, 18 loads for 4 pixels at r = 2 where one pixel per
// invocation loads 25. On lavapipe every load is a gather of its own. Body: common/tvl1_median.glsl.
// Taps clamped to the image, as tvl1_median.comp. CPU reference: vision::ref::median.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kRadius = 1;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer src;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;  // even
  int height;
} pc;

#define TVL1_MEDIAN_PAIRS src
#include "tvl1_median.glsl"

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height, row = w / 2;  // texels per row
  const int tx = g.x, y0 = 2 * g.y;  // the block's texel (x0, x0 + 1 with x0 = 2 tx) and first row
  if (2 * tx >= w || y0 >= h) return;
  vec2 c[6][6], m[2][2];
  tvl1_median_window(tx, y0, w, h, c);
  tvl1_median_block(c, m);
  imageStore(dst, y0 * row + tx, vec4(m[0][0], m[0][1]));
  if (y0 + 1 < h) imageStore(dst, (y0 + 1) * row + tx, vec4(m[1][0], m[1][1]));
}
