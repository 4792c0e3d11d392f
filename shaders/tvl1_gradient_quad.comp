#version 450
#extension GL_GOOGLE_include_directive : require
// tvl1_gradient.comp (dst = (I, Ix, Iy, 0) per pixel, IPOL's centered_gradient; the same values, the
// same operations) for widths that are multiples of 4, four pixels of a row per invocation, the image
// read through an rgba32f view (one texel = four pixels of a row): 5 loads for 4 pixels (the texel, its
// left and right neighbours' ends, the texels above and below) where one-pixel invocations load 20.
// On lavapipe every load is a gather of its own. Neighbours past the image are clamped to it, as
// MRNAV_CENTRAL_GRADIENT (image.glsl) clamps them. CPU reference: the image itself and
// vision::ref::gradient.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

layout(set = 0, binding = 0, rgba32f) uniform readonly restrict imageBuffer src;  // 4 pixels per texel
layout(set = 0, binding = 1, rgba32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int width;  // a multiple of 4
  int height;
} pc;

void main() {
  const ivec2 g = ivec2(gl_GlobalInvocationID.xy);
  const int w = pc.width, h = pc.height, row = w / 4;  // texels per row
  const int x0 = 4 * g.x, y = g.y;
  if (x0 >= w || y >= h) return;
  const int t = y * row + g.x;
  const vec4 c = imageLoad(src, t);
  const float left = x0 > 0 ? imageLoad(src, t - 1).w : c.x;       // I at max(x0 - 1, 0)
  const float right = x0 + 4 < w ? imageLoad(src, t + 1).x : c.w;  // I at min(x0 + 4, w - 1)
  const vec4 up = y > 0 ? imageLoad(src, t - row) : c, down = y < h - 1 ? imageLoad(src, t + row) : c;
  const float xs[6] = float[6](left, c.x, c.y, c.z, c.w, right);  // I at x0 - 1 .. x0 + 4, clamped
  for (int j = 0; j < 4; ++j)
    imageStore(dst, y * w + x0 + j, vec4(c[j], 0.5 * vec2(xs[j + 2] - xs[j], down[j] - up[j]), 0.0));
}
