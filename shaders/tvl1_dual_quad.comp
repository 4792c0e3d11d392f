#version 450
#extension GL_GOOGLE_include_directive : require
#include "tvl1_steps.glsl"
// The TV-L1 dual step of tvl1_dual.comp (the same values, the same operations per pixel) for levels of
// even width, four consecutive pixels of a row per invocation, u read through an rgba32f view (one texel
// = (u1, u2) of two pixels; an even width keeps every row on texel boundaries): 5 texel loads of u for
// the 4 pixels instead of 12. On lavapipe every load is a gather of its own, so fewer loads take less
// time (`mrnav bench flow` times the whole flow). p is read per pixel and written through a storage
// buffer, in place or into p_out, as in tvl1_dual.comp. CPU reference: vision::ref::tvl1_dual (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer u;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform readonly imageBuffer p;
layout(set = 0, binding = 2) writeonly buffer POut { vec4 p_out[]; };  // p itself or another buffer
layout(push_constant) uniform Push {
  int width;  // even
  int height;
  float taut;  // tau / theta
} pc;

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  const int x0 = 4 * g.x, y = g.y;
  if (x0 >= w || y >= h) return;
  const int i0 = y * w + x0, t0 = i0 / 2, row = w / 2;  // i0 is even
  // Pixels x0, x0 + 1 always exist (w is even); x0 + 2, x0 + 3 when the row goes on; x0 + 4 is the right
  // neighbour of the last one.
  const bool two = x0 + 2 < w, three = x0 + 4 < w, below = y < h - 1;
  const vec4 r0 = imageLoad(u, t0);
  const vec4 r1 = two ? imageLoad(u, t0 + 1) : vec4(0.0);
  const vec4 r2 = three ? imageLoad(u, t0 + 2) : vec4(0.0);
  const vec4 s0 = below ? imageLoad(u, t0 + row) : vec4(0.0);
  const vec4 s1 = below && two ? imageLoad(u, t0 + row + 1) : vec4(0.0);
  const vec2 a[5] = vec2[5](r0.xy, r0.zw, r1.xy, r1.zw, r2.xy);  // u at x0 .. x0 + 4
  const vec2 b[4] = vec2[4](s0.xy, s0.zw, s1.xy, s1.zw);         // u below x0 .. x0 + 3
  for (int o = 0; o < 4; ++o) {
    if (o == 2 && !two) break;
    vec2 dx = vec2(0.0), dy = vec2(0.0);  // forward differences of (u1, u2) along x and y
    if (x0 + o < w - 1) dx = a[o + 1] - a[o];
    if (below) dy = b[o] - a[o];
    p_out[i0 + o] = tvl1_dual_p(imageLoad(p, i0 + o), dx, dy, pc.taut);
  }
}
