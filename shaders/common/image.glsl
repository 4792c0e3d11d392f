// Shared helpers for image kernels. Images are row-major float buffers; pixel centres sit at integer
// coordinates (0, 0) .. (w-1, h-1). Interpolation clamps taps to the image (Neumann boundary, as in the
// IPOL TV-L1 reference). Coordinates are first clamped to [-2, n+1], which changes no result (all
// taps are clamped beyond that) and keeps wild flow from overflowing int conversions. Every function here has a double-precision twin in src/vision/ref/.
#ifndef MRNAV_IMAGE_GLSL
#define MRNAV_IMAGE_GLSL

int clamp_index(int i, int n) { return clamp(i, 0, n - 1); }

// Reflect-101 boundary (OpenCV's BORDER_REFLECT_101: ... 2 1 | 0 1 2 ... n-1 | n-2 ...).
int reflect101(int i, int n) {
  if (n == 1) return 0;
  int period = 2 * n - 2;
  i = abs(i) % period;
  return i < n ? i : period - i;
}

// Catmull-Rom cubic (Keys, a = -0.5), the IPOL reference's cubic_interpolation_cell.
float cubic(float v0, float v1, float v2, float v3, float t) {
  return v1 + 0.5 * t * (v2 - v0 + t * (2.0 * v0 - 5.0 * v1 + 4.0 * v2 - v3 + t * (3.0 * (v1 - v2) + v3 - v0)));
}

// The IPOL reference's centered_gradient at pixel P (ivec2) of a row-major W x H image in the r32f
// texel buffer BUF: interior (I[x+1] - I[x-1]) / 2, one-sided half differences on the border rows and
// columns, 0 on a 1-wide axis. A vec2 (Ix, Iy). CPU twin: vision::ref::gradient.
#define MRNAV_CENTRAL_GRADIENT(BUF, P, W, H)                                                          \
  (0.5 * vec2(imageLoad(BUF, (P).y * (W) + min((P).x + 1, (W) - 1)).x -                              \
                  imageLoad(BUF, (P).y * (W) + max((P).x - 1, 0)).x,                                  \
              imageLoad(BUF, min((P).y + 1, (H) - 1) * (W) + (P).x).x -                               \
                  imageLoad(BUF, max((P).y - 1, 0) * (W) + (P).x).x))

// BUF: an r32f texel buffer (imageBuffer) of a row-major w x h image.
#define MRNAV_DEFINE_SAMPLERS(NAME, BUF)                                                        \
  float NAME##_at(int x, int y, int w, int h) {                                                 \
    return imageLoad(BUF, clamp_index(y, h) * w + clamp_index(x, w)).x;                         \
  }                                                                                             \
  float NAME##_bilinear(float x, float y, int w, int h) {                                       \
    x = clamp(x, -2.0, float(w) + 1.0);                                                         \
    y = clamp(y, -2.0, float(h) + 1.0);                                                         \
    float fx = floor(x), fy = floor(y);                                                         \
    int x0 = int(fx), y0 = int(fy);                                                             \
    float tx = x - fx, ty = y - fy;                                                             \
    float a = mix(NAME##_at(x0, y0, w, h), NAME##_at(x0 + 1, y0, w, h), tx);                    \
    float b = mix(NAME##_at(x0, y0 + 1, w, h), NAME##_at(x0 + 1, y0 + 1, w, h), tx);            \
    return mix(a, b, ty);                                                                       \
  }                                                                                             \
  float NAME##_bicubic(float x, float y, int w, int h) {                                        \
    x = clamp(x, -2.0, float(w) + 1.0);                                                         \
    y = clamp(y, -2.0, float(h) + 1.0);                                                         \
    float fx = floor(x), fy = floor(y);                                                         \
    int x0 = int(fx), y0 = int(fy);                                                             \
    float tx = x - fx, ty = y - fy;                                                             \
    float r[4];                                                                                 \
    for (int j = 0; j < 4; ++j) {                                                               \
      int yy = y0 - 1 + j;                                                                      \
      r[j] = cubic(NAME##_at(x0 - 1, yy, w, h), NAME##_at(x0, yy, w, h),                        \
                   NAME##_at(x0 + 1, yy, w, h), NAME##_at(x0 + 2, yy, w, h), tx);               \
    }                                                                                           \
    return cubic(r[0], r[1], r[2], r[3], ty);                                                   \
  }

#endif
