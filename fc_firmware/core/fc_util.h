/* Small numeric helpers shared by the core modules (float, no libm beyond sqrtf/atan2f). */
#ifndef FC_UTIL_H
#define FC_UTIL_H

#include <math.h>
#include <stdint.h>

#define FC_PI 3.14159265f
#define FC_DEG2RAD (FC_PI / 180.0f)

/* Out of line (fc_math.c): on the AVR every float operation is a library call, and each
 * inlined copy of even a tiny helper costs flash. */
float fc_clampf(float v, float lo, float hi);
float fc_absf(float v);
/* NaN and +-inf fail (x - x is NaN for both); avoids relying on isfinite() on AVR. */
int fc_finitef(float v);
float fc_wrap_pi(float a);
void fc_cross3(const float a[3], const float b[3], float out[3]);
float fc_dot(const float *a, const float *b, uint8_t n);

/* CRC-16/MCRF4XX as MAVLink uses (X.25 polynomial), for the parameter store. */
static inline uint16_t fc_crc16_x25(const uint8_t *buf, uint16_t n) {
  uint16_t crc = 0xFFFF;
  for (uint16_t i = 0; i < n; i++) {
    uint8_t t = (uint8_t)(buf[i] ^ (uint8_t)(crc & 0xFF));
    t ^= (uint8_t)(t << 4);
    crc = (uint16_t)((crc >> 8) ^ ((uint16_t)t << 8) ^ ((uint16_t)t << 3) ^ (t >> 4));
  }
  return crc;
}

/* Quaternions are w-x-y-z, body FRD to world NED (DESIGN.md §5). Out of line (fc_math.c):
 * on the AVR every float operation is a library call, and inlined copies cost flash. */
typedef struct {
  float w, x, y, z;
} fc_quat_t;

/* By pointer: a 16-byte struct passed by value costs the AVR a stack copy at every call. */
void fc_quat_mul(const fc_quat_t *a, const fc_quat_t *b, fc_quat_t *out); /* out may alias */
void fc_quat_conj_mul(const fc_quat_t *a, const fc_quat_t *b, fc_quat_t *out); /* a^-1 (x) b */
void fc_quat_normalize(fc_quat_t *q); /* in place; the identity if degenerate */
/* ZYX Euler angles (roll, pitch, yaw) as MAVLink ATTITUDE reports them. */
void fc_quat_to_euler(const fc_quat_t *q, float *roll, float *pitch, float *yaw);
void fc_quat_from_euler(float roll, float pitch, float yaw, fc_quat_t *out);
/* v_world = R(q) v_body */
void fc_quat_rotate(const fc_quat_t *q, const float v[3], float out[3]);
float fc_quat_yaw(const fc_quat_t *q);
/* Body z axis in world axes: R(q) e3. */
void fc_quat_zaxis(const fc_quat_t *q, float out[3]);

#endif
