#version 450
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "tvl1_steps.glsl"
// The TV-L1 primal step of tvl1_primal.comp (the same values, the same operations per pixel) for levels
// of even width, four consecutive pixels of a row per invocation, u read and written through an rgba32f
// view (one texel = (u1, u2) of two pixels; an even width keeps every row on texel boundaries): p at the
// pixels and their left neighbour loaded once (5 loads, not 8), u in 2 loads and 2 stores, not 4 and 4.
// On lavapipe every load and store is a gather or scatter of its own. With kCheck each subgroup writes
// the sum of |u_new - u_old|^2 over its invocations' pixels, as tvl1_primal.comp (kSlots slots per
// workgroup). Only u at its own pixels is read and written: the in-place update is race-free.
// CPU reference: vision::ref::tvl1_primal (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kCheck = false;

layout(set = 0, binding = 0, rgba32f) uniform restrict imageBuffer u;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform readonly restrict imageBuffer p;
layout(set = 0, binding = 2, rgba32f) uniform readonly restrict imageBuffer terms;
layout(set = 0, binding = 3) writeonly buffer Partials { float partials[]; };
layout(push_constant) uniform Push {
  int width;  // even
  int height;
  float lt;     // lambda * theta
  float theta;
} pc;

const uint kSlots = gl_WorkGroupSize.x * gl_WorkGroupSize.y * gl_WorkGroupSize.z / 4;

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height;
  const int x0 = 4 * g.x, y = g.y;
  float change = 0.0;
  if (x0 < w && y < h) {
    const int i0 = y * w + x0, t0 = i0 / 2;  // i0 is even
    const bool two = x0 + 2 < w;             // pixels x0 + 2, x0 + 3 exist (x0, x0 + 1 always do)
    const int n = two ? 4 : 2;
    vec4 pl[5];  // p at x0 - 1 .. x0 + 3
    pl[0] = x0 > 0 ? imageLoad(p, i0 - 1) : vec4(0.0);
    pl[1] = imageLoad(p, i0);
    pl[2] = imageLoad(p, i0 + 1);
    pl[3] = two ? imageLoad(p, i0 + 2) : vec4(0.0);
    pl[4] = two ? imageLoad(p, i0 + 3) : vec4(0.0);
    const vec4 ua = imageLoad(u, t0), ub = two ? imageLoad(u, t0 + 1) : vec4(0.0);
    const vec2 a[4] = vec2[4](ua.xy, ua.zw, ub.xy, ub.zw);
    vec2 b[4];
    for (int o = 0; o < 4; ++o) {
      if (o == n) break;
      const int x = x0 + o;
      vec2 div = vec2(0.0);  // (div p1, div p2)
      if (x < w - 1) div += pl[o + 1].xz;
      if (x > 0) div -= pl[o].xz;
      if (y < h - 1) div += pl[o + 1].yw;
      if (y > 0) div -= imageLoad(p, i0 + o - w).yw;
      b[o] = tvl1_primal_u(a[o], imageLoad(terms, i0 + o), div, pc.lt, pc.theta);
      change += (b[o].x - a[o].x) * (b[o].x - a[o].x) + (b[o].y - a[o].y) * (b[o].y - a[o].y);
    }
    imageStore(u, t0, vec4(b[0], b[1]));
    if (two) imageStore(u, t0 + 1, vec4(b[2], b[3]));
  }
  if (kCheck) {
    const float sum = subgroupAdd(change);
    if (subgroupElect())
      partials[(gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * kSlots + gl_SubgroupID] = sum;
  }
}
