// Up one pyramid level for packed per-pixel vectors (tvl1_upsample_flow.comp: u = (u1, u2) as rg32f;
// TVL1_FORMAT names the texel format): dst(x, y) = gain * src(x * scale_x, y * scale_y), all channels at
// once, bicubic (specialization constant 3 = 1) or bilinear, taps clamped to the image. For the flow this
// is IPOL's zoom_in followed by the 1/zoom scaling. (The dual variable p goes up with u, bilinear, in
// tvl1_upsample_state.comp.)
// Texel buffers (imageBuffer, see gpu/kernel.hpp).
// CPU reference: vision::ref::resample per channel (double).
#ifndef MRNAV_TVL1_UPSAMPLE_GLSL
#define MRNAV_TVL1_UPSAMPLE_GLSL
#include "tvl1_sample.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool kBicubic = true;

layout(set = 0, binding = 0, TVL1_FORMAT) uniform readonly restrict imageBuffer src;
layout(set = 0, binding = 1, TVL1_FORMAT) uniform writeonly restrict imageBuffer dst;
layout(push_constant) uniform Push {
  int src_width;
  int src_height;
  int dst_width;
  int dst_height;
  float scale_x;
  float scale_y;
  float gain;
} pc;

void main() {
  const ivec2 q = ivec2(gl_GlobalInvocationID.xy);
  if (q.x >= pc.dst_width || q.y >= pc.dst_height) return;
  const Taps t = sample_taps(kBicubic, float(q.x) * pc.scale_x, float(q.y) * pc.scale_y, pc.src_width,
                             pc.src_height, pc.src_width);
  imageStore(dst, q.y * pc.dst_width + q.x, pc.gain * TVL1_SAMPLE_V(kBicubic, src, t));
}

#endif
