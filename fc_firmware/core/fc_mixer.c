/*
 * X-quad mixer in thrust space with saturation priority: roll/pitch first, then collective,
 * yaw last (PX4's "airmode off" order). Motor-loss mode solves roll, pitch and collective on
 * the three remaining rotors and leaves yaw free (it picks the yaw torque that zeroes the lost
 * rotor, which is the same solution).
 *
 * Geometry (FRD): rotor i at (x_i, y_i) = (+-d, +-d), d = L / sqrt(2); its thrust T_i acts
 * along -z, so tau_x = -sum y_i T_i, tau_y = sum x_i T_i, tau_z = sum s_i (km/kf) T_i with
 * s = +1 for counter-clockwise rotors (their drag torque turns the body clockwise, +yaw).
 */
#include <string.h>

#include "fc.h"

#define D FC_AF_ARM_XY_M
#define C FC_AF_YAW_RATIO_M
#define TMAX FC_AF_T_MAX_N
#define MOTOR_IDLE 0.08f /* normalised rotor-speed command when armed and idle */
/* reciprocals as constants: the AVR divides in ~500 cycles, multiplies in ~150 */
#define INV_4DD (1.0f / (4.0f * D * D))
#define INV_4C (1.0f / (4.0f * C))
#define INV_TMAX (1.0f / TMAX)

/* 0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW */
static const float RX[FC_MOTORS] = {D, -D, D, -D};
static const float RY[FC_MOTORS] = {D, -D, -D, D};
static const float RS[FC_MOTORS] = {1.0f, 1.0f, -1.0f, -1.0f};

static void delivered(fc_state_t *st, const float t[FC_MOTORS]) {
  float tx = 0, ty = 0, tz = 0;
  for (int i = 0; i < FC_MOTORS; i++) {
    tx -= RY[i] * t[i];
    ty += RX[i] * t[i];
    tz += RS[i] * C * t[i];
  }
  st->torque_out[0] = tx;
  st->torque_out[1] = ty;
  st->torque_out[2] = tz;
}

/* lost < 0: normal four-rotor mixing. lost = k: the yaw torque is not controlled but chosen
 * so that rotor k's share is exactly zero, which is the three-rotor solution of
 * [sum T; tau_x; tau_y] with yaw left free. */
static void mix(fc_state_t *st, float t[FC_MOTORS], int8_t lost) {
  float tau[3];
  memcpy(tau, st->torque_cmd, sizeof(tau));
  if (lost >= 0) {
    /* Three rotors can only push: the rotor opposite the lost one gives
     * T_opp = (y_k tau_x - x_k tau_y) / (2 d^2), which must stay >= 0. A roll/pitch demand on
     * the wrong side of that line is projected onto it (the spinning body brings the
     * direction round again within half a turn). */
    float nx = RY[lost], ny = -RX[lost];
    float side = nx * tau[0] + ny * tau[1];
    if (side < 0.0f) {
      float k = side / (nx * nx + ny * ny);
      tau[0] -= k * nx;
      tau[1] -= k * ny;
    }
  }
  float rp[FC_MOTORS], lo = 1e9f, hi = -1e9f;
  uint8_t sat = 0;
  for (uint8_t i = 0; i < FC_MOTORS; i++) {
    rp[i] = (-RY[i] * tau[0] + RX[i] * tau[1]) * INV_4DD;
    if (rp[i] < lo) lo = rp[i];
    if (rp[i] > hi) hi = rp[i];
  }
  /* 1. roll/pitch differential must fit the thrust range: scale it down if not */
  float spread = hi - lo;
  if (spread > TMAX) {
    float k = TMAX / spread;
    for (uint8_t i = 0; i < FC_MOTORS; i++) rp[i] *= k;
    lo *= k;
    hi *= k;
    sat = 1;
  }
  /* 2. collective shifted (sacrificed) so that every rotor stays inside [0, TMAX]. With
   * ground contact it is never raised: the roll/pitch differential is scaled down to fit
   * under it instead (PX4's airmode off; ArduPilot lowers its throttle mix when landing).
   * Raising it there turned a low thrust asked into hover thrust on the rotors that push a
   * vehicle tipped on the floor up: a three-rotor touchdown then hopped and slid for 2 s. */
  float base = st->thrust_sp_n * 0.25f;
  if (st->contact_hold && base < -lo) {
    float k = base > 0.0f ? base / -lo : 0.0f; /* lo < 0 here */
    for (uint8_t i = 0; i < FC_MOTORS; i++) rp[i] *= k;
    hi *= k;
    lo = -base;
    sat = 1;
  }
  float b = fc_clampf(base, -lo, TMAX - hi);
  if (b != base) sat = 1;
  /* 3. yaw: commanded (four rotors), scaled by ky <= 1 so that no rotor leaves [0, TMAX]
   * (rotor i's share y = s_i yaw_share needs b + rp_i + ky y within range: ky <= (TMAX -
   * v) / y for y > 0, ky <= -v / y for y < 0), or, three rotors, whatever zeroes the lost
   * one (s_k = +-1, so dividing by it is multiplying) */
  float yaw_share = lost >= 0 ? -(b + rp[lost]) * RS[lost] : tau[2] * INV_4C;
  float ky = 1.0f;
  for (uint8_t i = 0; i < FC_MOTORS && lost < 0; i++) {
    float y = RS[i] * yaw_share;
    if (y != 0.0f) {
      float c = ((y > 0.0f ? TMAX : 0.0f) - (b + rp[i])) / y;
      if (c < ky) ky = c > 0.0f ? c : 0.0f;
    }
  }
  if (ky < 1.0f) sat = 1;
  for (uint8_t i = 0; i < FC_MOTORS; i++) {
    float v = b + rp[i] + ky * RS[i] * yaw_share;
    if (v < 0.0f || v > TMAX) sat = 1;
    t[i] = fc_clampf(v, 0.0f, TMAX);
  }
  if (lost >= 0) t[lost] = 0.0f;
  st->mixer_saturated = sat;
}

void fc_mix(fc_state_t *st) {
  float t[FC_MOTORS];
  mix(st, t, st->mode == FC_MODE_MOTOR_LOSS ? st->lost_motor : (int8_t)-1);
  delivered(st, t);
  for (int i = 0; i < FC_MOTORS; i++) {
    st->motor_thrust_n[i] = t[i];
    /* T = kf w^2 and w = u w_max  =>  u = sqrt(T / kf) / w_max = sqrt(T / T_max) */
    float u = sqrtf(t[i] * INV_TMAX);
    uint8_t lost = (i == st->lost_motor && st->mode == FC_MODE_MOTOR_LOSS);
    st->motor_u[i] = lost ? 0.0f : fc_clampf(u, MOTOR_IDLE, 1.0f);
  }
  if (st->mixer_saturated) st->sat_steps++;
}

uint16_t fc_pwm_us(float u) { return (uint16_t)(1000.0f + 1000.0f * u); }
