#version 450
#extension GL_GOOGLE_include_directive : require
// convert_u8.comp (the same values) four pixels of a row per invocation, for widths and row_bytes that
// are multiples of 4: the four pixels' 1, 2 or 3 whole words loaded once (one load per pixel and byte
// in convert_u8.comp), the four greys stored as one texel of an rgba32f view. On lavapipe every load
// and store is a gather or scatter of its own. Texel buffers (gpu/kernel.hpp).
// CPU reference: vision::ref::u8_to_float.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
#include "convert_u8.glsl"

layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer dst;  // 4 pixels per texel

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  const int x0 = 4 * p.x;
  if (x0 >= pc.width || p.y >= pc.height) return;
  const int first = (p.y * pc.row_bytes + kBytesPerPixel * x0) >> 2;  // a word boundary
  uint words[3];
  for (int k = 0; k < kBytesPerPixel; ++k) words[k] = imageLoad(src, first + k).x;
  vec4 g;
  for (int j = 0; j < 4; ++j) {
    const int o = kBytesPerPixel * j;  // the pixel's first byte in the words
    if (kFormat <= 1) g[j] = CONVERT_BYTE(words, o);
    else g[j] = convert_grey(CONVERT_BYTE(words, o), CONVERT_BYTE(words, o + 1), CONVERT_BYTE(words, o + 2));
  }
  imageStore(dst, (p.y * pc.width + x0) >> 2, g * pc.scale);
}
