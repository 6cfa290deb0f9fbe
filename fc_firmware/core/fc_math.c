/* Quaternion helpers (see fc_util.h). */
#include "fc_util.h"

float fc_clampf(float v, float lo, float hi) { return v < lo ? lo : (v > hi ? hi : v); }
float fc_absf(float v) { return v < 0 ? -v : v; }
int fc_finitef(float v) { return (v - v) == 0.0f; }
float fc_wrap_pi(float a) {
  while (a > FC_PI) a -= 2.0f * FC_PI;
  while (a < -FC_PI) a += 2.0f * FC_PI;
  return a;
}

fc_quat_t fc_quat_mul(fc_quat_t a, fc_quat_t b) {
  fc_quat_t r;
  r.w = a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z;
  r.x = a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y;
  r.y = a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x;
  r.z = a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w;
  return r;
}
fc_quat_t fc_quat_conj(fc_quat_t q) {
  fc_quat_t r = {q.w, -q.x, -q.y, -q.z};
  return r;
}
fc_quat_t fc_quat_normalize(fc_quat_t q) {
  float n = sqrtf(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  if (!(n > 1e-6f)) {
    fc_quat_t id = {1, 0, 0, 0};
    return id;
  }
  float inv = 1.0f / n;
  fc_quat_t r = {q.w * inv, q.x * inv, q.y * inv, q.z * inv};
  return r;
}
/* ZYX Euler angles (roll, pitch, yaw) as MAVLink ATTITUDE reports them. */
void fc_quat_to_euler(fc_quat_t q, float *roll, float *pitch, float *yaw) {
  *roll = atan2f(2.0f * (q.w * q.x + q.y * q.z), 1.0f - 2.0f * (q.x * q.x + q.y * q.y));
  float s = fc_clampf(2.0f * (q.w * q.y - q.z * q.x), -1.0f, 1.0f);
  *pitch = asinf(s);
  *yaw = atan2f(2.0f * (q.w * q.z + q.x * q.y), 1.0f - 2.0f * (q.y * q.y + q.z * q.z));
}
fc_quat_t fc_quat_from_euler(float roll, float pitch, float yaw) {
  float cr = cosf(roll * 0.5f), sr = sinf(roll * 0.5f);
  float cp = cosf(pitch * 0.5f), sp = sinf(pitch * 0.5f);
  float cy = cosf(yaw * 0.5f), sy = sinf(yaw * 0.5f);
  fc_quat_t q = {cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                 cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy};
  return q;
}
/* v_world = R(q) v_body */
void fc_quat_rotate(fc_quat_t q, const float v[3], float out[3]) {
  float xx = q.x * q.x, yy = q.y * q.y, zz = q.z * q.z;
  float xy = q.x * q.y, xz = q.x * q.z, yz = q.y * q.z;
  float wx = q.w * q.x, wy = q.w * q.y, wz = q.w * q.z;
  out[0] = (1 - 2 * (yy + zz)) * v[0] + 2 * (xy - wz) * v[1] + 2 * (xz + wy) * v[2];
  out[1] = 2 * (xy + wz) * v[0] + (1 - 2 * (xx + zz)) * v[1] + 2 * (yz - wx) * v[2];
  out[2] = 2 * (xz - wy) * v[0] + 2 * (yz + wx) * v[1] + (1 - 2 * (xx + yy)) * v[2];
}


float fc_quat_yaw(fc_quat_t q) {
  return atan2f(2.0f * (q.w * q.z + q.x * q.y), 1.0f - 2.0f * (q.y * q.y + q.z * q.z));
}

void fc_quat_zaxis(fc_quat_t q, float out[3]) {
  out[0] = 2.0f * (q.x * q.z + q.w * q.y);
  out[1] = 2.0f * (q.y * q.z - q.w * q.x);
  out[2] = 1.0f - 2.0f * (q.x * q.x + q.y * q.y);
}
