#version 450
#extension GL_GOOGLE_include_directive : require
#include "image.glsl"
// Resampling for pyramids (any factor) and flow upsampling: dst(x, y) = gain * src(x * scale_x,
// y * scale_y), bicubic (specialization constant 3 = 1) or bilinear, taps clamped to the image.
// This is the IPOL reference's zoom_out (after its Gaussian pre-filter) and zoom_in.
// CPU reference: vision::ref::resample (double).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;

layout(set = 0, binding = 0, r32f) uniform readonly restrict imageBuffer src;  // texel buffers (gpu/kernel.hpp)
layout(set = 0, binding = 1, r32f) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int src_width;
  int src_height;
  int dst_width;
  int dst_height;
  float scale_x;
  float scale_y;
  float gain;
} pc;

MRNAV_DEFINE_SAMPLERS(img, src)

void main() {
  const ivec2 p = ivec2(gl_GlobalInvocationID.xy);
  if (p.x >= pc.dst_width || p.y >= pc.dst_height) return;
  const float x = float(p.x) * pc.scale_x, y = float(p.y) * pc.scale_y;
  const float v = kBicubic ? img_bicubic(x, y, pc.src_width, pc.src_height)
                           : img_bilinear(x, y, pc.src_width, pc.src_height);
  imageStore(dst, p.y * pc.dst_width + p.x, vec4(pc.gain * v));
}
