#version 450
#extension GL_GOOGLE_include_directive : require
// 8-bit camera pixels to float grey, one pixel per invocation (formats and conventions:
// common/convert_u8.glsl; convert_u8_quad.comp takes four when the width and row_bytes allow).
// Texel buffers (gpu/kernel.hpp). CPU reference: vision::ref::u8_to_float.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
#include "convert_u8.glsl"

layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;

float byte_at(int offset) {
  const uint word[1] = uint[1](imageLoad(src, offset >> 2).x);
  return CONVERT_BYTE(word, offset & 3);
}

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.width || p.y >= pc.height) return;
  const int o = p.y * pc.row_bytes + kBytesPerPixel * p.x;
  float g;
  if (kFormat <= 1) g = byte_at(o);  // GREY, or YUYV's luma
  else g = convert_grey(byte_at(o), byte_at(o + 1), byte_at(o + 2));
  imageStore(dst, p.y * pc.width + p.x, vec4(g * pc.scale));
}
