/*
 * Vector and quaternion helpers (see fc_util.h). Written as small loops over index tables
 * on purpose: on the AVR each float operation in the source is a library call site of
 * ~30 bytes, so a loop with one multiply site costs a fraction of the unrolled formula.
 */
#include "fc_platform.h"
#include "fc_util.h"

float fc_clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }
float fc_absf(float v) { return v < 0 ? -v : v; }
int fc_finitef(float v) { return (v - v) == 0.0f; }
float fc_wrap_pi(float a) {
  while (a > FC_PI) a -= 2.0f * FC_PI;
  while (a < -FC_PI) a += 2.0f * FC_PI;
  return a;
}

static const uint8_t NEXT[3] FC_ROM = {1, 2, 0}, PREV[3] FC_ROM = {2, 0, 1};

void fc_cross3(const float a[3], const float b[3], float out[3]) {
  float r[3];
  for (uint8_t i = 0; i < 3; i++) {
    uint8_t n = FC_ROM_BYTE(&NEXT[i]), p = FC_ROM_BYTE(&PREV[i]);
    r[i] = a[n] * b[p] - a[p] * b[n];
  }
  for (uint8_t i = 0; i < 3; i++) out[i] = r[i];
}

float fc_dot(const float *a, const float *b, uint8_t n) {
  float s = 0.0f;
  for (uint8_t i = 0; i < n; i++) s += a[i] * b[i];
  return s;
}

/* Hamilton product: r_i = sum_j (-1)^NEG[i][j] a_j b_IDX[i][j] (w, x, y, z order) */
static const uint8_t QIDX[4][4] FC_ROM = {{0, 1, 2, 3}, {1, 0, 3, 2}, {2, 3, 0, 1}, {3, 2, 1, 0}};
static const uint8_t QNEG[4][4] FC_ROM = {{0, 1, 1, 1}, {0, 0, 0, 1}, {0, 1, 0, 0}, {0, 0, 1, 0}};

static void to_arr(const fc_quat_t *q, float a[4]) {
  a[0] = q->w;
  a[1] = q->x;
  a[2] = q->y;
  a[3] = q->z;
}

static void from_arr(const float a[4], fc_quat_t *q) {
  q->w = a[0];
  q->x = a[1];
  q->y = a[2];
  q->z = a[3];
}

static void mul_arr(const float pa[4], const float pb[4], fc_quat_t *out) {
  float r[4];
  for (uint8_t i = 0; i < 4; i++) {
    float s = 0.0f;
    for (uint8_t j = 0; j < 4; j++) {
      float t = pa[j] * pb[FC_ROM_BYTE(&QIDX[i][j])];
      s = FC_ROM_BYTE(&QNEG[i][j]) ? s - t : s + t;
    }
    r[i] = s;
  }
  from_arr(r, out);
}

void fc_quat_mul(const fc_quat_t *a, const fc_quat_t *b, fc_quat_t *out) {
  float pa[4], pb[4];
  to_arr(a, pa);
  to_arr(b, pb);
  mul_arr(pa, pb, out);
}

void fc_quat_conj_mul(const fc_quat_t *a, const fc_quat_t *b, fc_quat_t *out) {
  float pa[4], pb[4];
  to_arr(a, pa);
  to_arr(b, pb);
  for (uint8_t i = 1; i < 4; i++) pa[i] = -pa[i];
  mul_arr(pa, pb, out);
}

void fc_quat_normalize(fc_quat_t *q) {
  float p[4];
  to_arr(q, p);
  float n = sqrtf(fc_dot(p, p, 4));
  if (!(n > 1e-6f)) {
    p[0] = 1.0f;
    p[1] = p[2] = p[3] = 0.0f;
    n = 1.0f;
  }
  float inv = 1.0f / n;
  for (uint8_t i = 0; i < 4; i++) p[i] *= inv;
  from_arr(p, q);
}

void fc_quat_to_euler(const fc_quat_t *q, float *roll, float *pitch, float *yaw) {
  *roll = atan2f(2.0f * (q->w * q->x + q->y * q->z), 1.0f - 2.0f * (q->x * q->x + q->y * q->y));
  *pitch = asinf(fc_clampf(2.0f * (q->w * q->y - q->z * q->x), -1.0f, 1.0f));
  *yaw = fc_quat_yaw(q);
}

/* q = q_z(yaw) (x) q_y(pitch) (x) q_x(roll) */
void fc_quat_from_euler(float roll, float pitch, float yaw, fc_quat_t *out) {
  float ang[3] = {roll, pitch, yaw};
  float q[4] = {1.0f, 0.0f, 0.0f, 0.0f};
  for (int8_t i = 2; i >= 0; i--) {
    float r[4] = {cosf(0.5f * ang[i]), 0.0f, 0.0f, 0.0f};
    r[i + 1] = sinf(0.5f * ang[i]);
    mul_arr(q, r, out);
    to_arr(out, q);
  }
}

/* v_world = R(q) v_body = v + w t + u x t with t = 2 u x v, u = (x, y, z) */
void fc_quat_rotate(const fc_quat_t *q, const float v[3], float out[3]) {
  const float u[3] = {q->x, q->y, q->z};
  float t[3], ut[3];
  fc_cross3(u, v, t);
  for (uint8_t i = 0; i < 3; i++) t[i] *= 2.0f;
  fc_cross3(u, t, ut);
  for (uint8_t i = 0; i < 3; i++) out[i] = v[i] + q->w * t[i] + ut[i];
}

float fc_quat_yaw(const fc_quat_t *q) {
  return atan2f(2.0f * (q->w * q->z + q->x * q->y), 1.0f - 2.0f * (q->y * q->y + q->z * q->z));
}

void fc_quat_zaxis(const fc_quat_t *q, float out[3]) {
  const float e3[3] = {0.0f, 0.0f, 1.0f};
  fc_quat_rotate(q, e3, out);
}
