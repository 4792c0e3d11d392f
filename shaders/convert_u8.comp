#version 450
#extension GL_GOOGLE_include_directive : require
// 8-bit camera pixels to float grey. Formats (specialization constant 3): 0 GREY, 1 YUYV (luma at even
// bytes), 2 RGB24, 3 BGR24 (grey = 0.299 R + 0.587 G + 0.114 B, ITU-R 601). Rows may be padded
// (row_bytes, V4L2 bytesperline). Output = grey * scale.  CPU reference: vision::ref::u8_to_float.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int kFormat = 0;

// Texel buffers (gpu/kernel.hpp): the bytes read as 32-bit words, the grey written as floats.
layout(set = 0, binding = 0, r32ui) uniform readonly restrict uimageBuffer src;
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;
  int height;
  int row_bytes;
  float scale;
} pc;

float byte_at(int offset) { return float((imageLoad(src, offset >> 2).x >> uint((offset & 3) * 8)) & 0xffu); }

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.width || p.y >= pc.height) return;
  const int row = p.y * pc.row_bytes;
  float g;
  if (kFormat == 0) {
    g = byte_at(row + p.x);
  } else if (kFormat == 1) {
    g = byte_at(row + 2 * p.x);
  } else {
    const int o = row + 3 * p.x;
    const float c0 = byte_at(o), c1 = byte_at(o + 1), c2 = byte_at(o + 2);
    const float r = kFormat == 2 ? c0 : c2;
    const float b = kFormat == 2 ? c2 : c0;
    g = 0.299 * r + 0.587 * c1 + 0.114 * b;
  }
  imageStore(dst, p.y * pc.width + p.x, vec4(g * pc.scale));
}
