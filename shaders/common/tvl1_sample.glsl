// Interpolated samples of several row-major images at one position: the tap indices and weights are
// computed once and applied to each image (warping I1 and its gradient, upsampling packed flow). Same
// conventions as image.glsl: pixel centres at integers, taps clamped to the image (Neumann boundary),
// the position first clamped to [-2, n+1]; bicubic = Catmull-Rom (Keys, a = -0.5), written as weights.
// CPU twins: vision::ref::sample_bicubic / sample_bilinear (double).
#ifndef MRNAV_TVL1_SAMPLE_GLSL
#define MRNAV_TVL1_SAMPLE_GLSL

struct Taps {
  ivec4 col;  // clamped column indices
  ivec4 row;  // clamped row indices times the row length
  vec4 wx;
  vec4 wy;
};

vec4 catmull_rom(float t) {
  const float t2 = t * t, t3 = t2 * t;
  return 0.5 * vec4(-t + 2.0 * t2 - t3, 2.0 - 5.0 * t2 + 3.0 * t3, t + 4.0 * t2 - 3.0 * t3, t3 - t2);
}

// Bicubic: 4 x 4 taps. Bilinear: the first two of col, row, wx and wy are used.
Taps sample_taps(bool bicubic, float x, float y, int w, int h, int stride) {
  x = clamp(x, -2.0, float(w) + 1.0);
  y = clamp(y, -2.0, float(h) + 1.0);
  const float fx = floor(x), fy = floor(y);
  const int x0 = int(fx), y0 = int(fy);
  const float tx = x - fx, ty = y - fy;
  Taps t;
  if (bicubic) {
    t.col = clamp(ivec4(x0 - 1, x0, x0 + 1, x0 + 2), 0, w - 1);
    t.row = clamp(ivec4(y0 - 1, y0, y0 + 1, y0 + 2), 0, h - 1) * stride;
    t.wx = catmull_rom(tx);
    t.wy = catmull_rom(ty);
  } else {
    t.col = clamp(ivec4(x0, x0 + 1, x0 + 1, x0 + 1), 0, w - 1);
    t.row = clamp(ivec4(y0, y0 + 1, y0 + 1, y0 + 1), 0, h - 1) * stride;
    t.wx = vec4(1.0 - tx, tx, 0.0, 0.0);
    t.wy = vec4(1.0 - ty, ty, 0.0, 0.0);
  }
  return t;
}

// Scalar samples of an r32f texel buffer.
#define TVL1_ROW4(BUF, T, R)                                                                         \
  vec4(imageLoad(BUF, R + T.col.x).x, imageLoad(BUF, R + T.col.y).x, imageLoad(BUF, R + T.col.z).x,  \
       imageLoad(BUF, R + T.col.w).x)
#define TVL1_BICUBIC(BUF, T)                                                                         \
  dot(T.wy, vec4(dot(T.wx, TVL1_ROW4(BUF, T, T.row.x)), dot(T.wx, TVL1_ROW4(BUF, T, T.row.y)),       \
                 dot(T.wx, TVL1_ROW4(BUF, T, T.row.z)), dot(T.wx, TVL1_ROW4(BUF, T, T.row.w))))
#define TVL1_BILINEAR(BUF, T)                                                                        \
  mix(mix(imageLoad(BUF, T.row.x + T.col.x).x, imageLoad(BUF, T.row.x + T.col.y).x, T.wx.y),         \
      mix(imageLoad(BUF, T.row.y + T.col.x).x, imageLoad(BUF, T.row.y + T.col.y).x, T.wx.y), T.wy.y)
#define TVL1_SAMPLE(BICUBIC, BUF, T) ((BICUBIC) ? TVL1_BICUBIC(BUF, T) : TVL1_BILINEAR(BUF, T))

// Vector samples of a texel buffer of packed pixels (every channel of imageLoad at once).
#define TVL1_ROW4_V(BUF, T, R)                                                                       \
  (T.wx.x * imageLoad(BUF, R + T.col.x) + T.wx.y * imageLoad(BUF, R + T.col.y) +                     \
   T.wx.z * imageLoad(BUF, R + T.col.z) + T.wx.w * imageLoad(BUF, R + T.col.w))
#define TVL1_BICUBIC_V(BUF, T)                                                                       \
  (T.wy.x * TVL1_ROW4_V(BUF, T, T.row.x) + T.wy.y * TVL1_ROW4_V(BUF, T, T.row.y) +                   \
   T.wy.z * TVL1_ROW4_V(BUF, T, T.row.z) + T.wy.w * TVL1_ROW4_V(BUF, T, T.row.w))
#define TVL1_BILINEAR_V(BUF, T)                                                                      \
  mix(mix(imageLoad(BUF, T.row.x + T.col.x), imageLoad(BUF, T.row.x + T.col.y), T.wx.y),             \
      mix(imageLoad(BUF, T.row.y + T.col.x), imageLoad(BUF, T.row.y + T.col.y), T.wx.y), T.wy.y)
#define TVL1_SAMPLE_V(BICUBIC, BUF, T) ((BICUBIC) ? TVL1_BICUBIC_V(BUF, T) : TVL1_BILINEAR_V(BUF, T))

#endif
