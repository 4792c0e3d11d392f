#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// The fused dual-then-primal step of tvl1_dual_primal.comp (the same values, the same operations per
// pixel) for levels of even width, four consecutive pixels of a row per invocation, u read and written
// through rgba32f views (one texel = (u1, u2) of two pixels; an even width keeps every row on texel
// boundaries). The invocation computes the new p of its 4 pixels and of their left neighbour (5 duals)
// and of the 4 pixels above (4), against 12 duals for 4 one-pixel invocations; it loads u in 10
// texels, p 9 times and the terms 4 times, where those load 28, 12 and 4. On lavapipe every load is a
// gather of its own. CPU reference: vision::ref::tvl1_dual then vision::ref::tvl1_primal (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer u_in;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer p_in;
layout(set = 0, binding = 2, rgba32f) uniform readonly restrict imageBuffer terms;
layout(set = 0, binding = 3, rgba32f) uniform writeonly restrict imageBuffer u_out;  // pixel pairs
layout(set = 0, binding = 4) writeonly restrict buffer POut { vec4 p_out[]; };
layout(push_constant) uniform Push {
  int width;  // even
  int height;
  float lt;     // lambda * theta
  float theta;
  float taut;   // tau / theta
} pc;

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height, row = w / 2;
  const int x0 = 4 * g.x, y = g.y;
  if (x0 >= w || y >= h) return;
  const int i0 = y * w + x0, t0 = i0 / 2;  // i0 is even
  // Pixels x0, x0 + 1 always exist (w is even); x0 + 2, x0 + 3 when the row goes on.
  const bool left = x0 > 0, two = x0 + 2 < w, three = x0 + 4 < w, up = y > 0, down = y < h - 1;
  const int n = two ? 4 : 2;
  // u of row y at x0 - 2 .. x0 + 5, of row y + 1 at x0 - 2 .. x0 + 3, of row y - 1 at x0 .. x0 + 5
  // (entries past the image are zero and never used).
  vec2 uy[8], ud[6], uu[6];
  {
    const vec4 a = left ? imageLoad(u_in, t0 - 1) : vec4(0.0), b = imageLoad(u_in, t0);
    const vec4 c = two ? imageLoad(u_in, t0 + 1) : vec4(0.0), d = three ? imageLoad(u_in, t0 + 2) : vec4(0.0);
    uy = vec2[8](a.xy, a.zw, b.xy, b.zw, c.xy, c.zw, d.xy, d.zw);
  }
  if (down) {
    const vec4 a = left ? imageLoad(u_in, t0 + row - 1) : vec4(0.0), b = imageLoad(u_in, t0 + row);
    const vec4 c = two ? imageLoad(u_in, t0 + row + 1) : vec4(0.0);
    ud = vec2[6](a.xy, a.zw, b.xy, b.zw, c.xy, c.zw);
  }
  if (up) {
    const vec4 b = imageLoad(u_in, t0 - row), c = two ? imageLoad(u_in, t0 - row + 1) : vec4(0.0);
    const vec4 d = three ? imageLoad(u_in, t0 - row + 2) : vec4(0.0);
    uu = vec2[6](b.xy, b.zw, c.xy, c.zw, d.xy, d.zw);
  }
  // New p of row y at x0 - 1 + j (j = 0 .. 4; the left neighbour's only when there is one).
  vec4 pn[5];
  for (int j = 0; j < 5; ++j) {
    const int x = x0 - 1 + j;
    if ((j == 0 && !left) || j > n) {
      pn[j] = vec4(0.0);
      continue;
    }
    const vec2 a = uy[j + 1];
    pn[j] = tvl1_dual_p(imageLoad(p_in, i0 - 1 + j), x < w - 1 ? uy[j + 2] - a : vec2(0.0),
                        down ? ud[j + 1] - a : vec2(0.0), pc.taut);
  }
  vec2 b[4];
  for (int o = 0; o < 4; ++o) {
    if (o == n) break;
    const int x = x0 + o;
    const vec2 a = uy[o + 2];
    vec2 div = vec2(0.0);  // (div p1, div p2) of the new p, summed in tvl1_primal.comp's order
    if (x < w - 1) div += pn[o + 1].xz;
    if (x > 0) div -= pn[o].xz;
    if (down) div += pn[o + 1].yw;
    if (up) {  // the upper neighbour's new p: its lower neighbour is this pixel
      const vec2 t = uu[o];
      const vec4 pt = tvl1_dual_p(imageLoad(p_in, i0 + o - w), x < w - 1 ? uu[o + 1] - t : vec2(0.0), a - t, pc.taut);
      div -= pt.yw;
    }
    p_out[i0 + o] = pn[o + 1];
    b[o] = tvl1_primal_u(a, imageLoad(terms, i0 + o), div, pc.lt, pc.theta);
  }
  imageStore(u_out, t0, vec4(b[0], b[1]));
  if (two) imageStore(u_out, t0 + 1, vec4(b[2], b[3]));
}
