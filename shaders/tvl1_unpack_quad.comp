#version 450
#extension GL_GOOGLE_include_directive : require
// tvl1_unpack.comp (the same copy) four pixels per invocation, for pixel counts that are multiples of 4:
// the packed (u1, u2) of four pixels in two rgba32f texels, u and v written one rgba32f texel each (2
// loads and 2 stores for 4 pixels instead of 4 and 8; on lavapipe each is a gather or scatter).
// CPU reference: a copy (tests compare it exactly).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer src;  // pixel pairs
layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer u;   // 4 pixels per texel
layout(set = 0, binding = 2, rgba32f) uniform writeonly restrict imageBuffer v;
layout(push_constant) uniform Push {
  int count;  // pixels, a multiple of 4
} pc;

void main() {
  const int t = int(gl_GlobalInvocationID.x);  // pixels 4t .. 4t + 3
  if (4 * t >= pc.count) return;
  const vec4 a = imageLoad(src, 2 * t), b = imageLoad(src, 2 * t + 1);
  imageStore(u, t, vec4(a.x, a.z, b.x, b.z));
  imageStore(v, t, vec4(a.y, a.w, b.y, b.w));
}
