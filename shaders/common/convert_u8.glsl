// Shared by convert_u8.comp and convert_u8_quad.comp: 8-bit camera pixels to float grey. Formats
// (specialization constant 3, kFormat): 0 GREY, 1 YUYV (luma at even bytes), 2 RGB24, 3 BGR24 (grey =
// 0.299 R + 0.587 G + 0.114 B, ITU-R 601). Rows may be padded (row_bytes, V4L2 bytesperline). Output =
// grey * scale. The bytes are read as 32-bit words (r32ui texel buffer). CPU reference:
// vision::ref::u8_to_float.
#ifndef MRNAV_CONVERT_U8_GLSL
#define MRNAV_CONVERT_U8_GLSL

layout(constant_id = 3) const int kFormat = 0;
const int kBytesPerPixel = kFormat == 0 ? 1 : kFormat == 1 ? 2 : 3;

layout(set = 0, binding = 0, r32ui) uniform readonly restrict uimageBuffer src;
layout(push_constant) uniform Push {
  int width;
  int height;
  int row_bytes;
  float scale;
} pc;

// Byte k of a run of words.
#define CONVERT_BYTE(WORDS, K) float(((WORDS)[(K) >> 2] >> uint(((K) & 3) * 8)) & 0xffu)

float convert_grey(float c0, float c1, float c2) {
  const float r = kFormat == 2 ? c0 : c2;
  const float b = kFormat == 2 ? c2 : c0;
  return 0.299 * r + 0.587 * c1 + 0.114 * b;
}

#endif
