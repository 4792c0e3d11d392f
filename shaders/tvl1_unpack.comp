#version 450
#extension GL_GOOGLE_include_directive : require
// The solver's packed flow (u1, u2) per pixel to the planar u and v buffers other stages read.
// CPU reference: a copy (tests compare it exactly).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rg32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer u;
layout(set = 0, binding = 2, r32f) uniform writeonly restrict imageBuffer v;
layout(push_constant) uniform Push {
  int count;
} pc;

void main() {
  const int i = int(gl_GlobalInvocationID.x);
  if (i >= pc.count) return;
  const vec2 f = imageLoad(src, i).xy;
  imageStore(u, i, vec4(f.x));
  imageStore(v, i, vec4(f.y));
}
