#version 450
#extension GL_GOOGLE_include_directive : require
// The dual variable p = (p11, p12, p21, p22) up one pyramid level (body and reference:
// common/tvl1_upsample.glsl).
#define TVL1_FORMAT rgba32f
#include "tvl1_upsample.glsl"
