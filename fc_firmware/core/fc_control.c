/*
 * Control: position loop (PD with velocity feed-forward and limits, integral for the
 * hover-thrust and wind offsets) -> attitude setpoint + collective; attitude loop by the
 * selected controller: LQR (default), PID, or feedback linearisation + PD.
 */
#ifndef FC_SPIN_COMP_EXTRA
#define FC_SPIN_COMP_EXTRA 0.5f
#endif
#include <string.h>

#include "fc.h"

#define FC_G FC_AF_GRAVITY_M_S2

static const float LQR_VEG[3][3] = {FC_LQR_VEG_ROLL, FC_LQR_VEG_PITCH, FC_LQR_VEG_YAW};
static const float LQR_PAPER[3][3] = {FC_LQR_PAPER_ROLL, FC_LQR_PAPER_PITCH, FC_LQR_PAPER_YAW};
static const float INERTIA[3] = {FC_AF_IXX, FC_AF_IYY, FC_AF_IZZ};

void fc_control_reset(fc_state_t *st) { memset(&st->ctl, 0, sizeof(st->ctl)); }

/* Thrust vector F (NED, N) and yaw -> attitude whose body z is -F/|F| (thrust acts along
 * -z): q = q_yaw (x) q_tilt, q_tilt the shortest rotation from e3 to z in the heading frame,
 * q = [1 + a.b, a x b] normalised for a = e3 (the two-vector quaternion). */
static void attitude_from_thrust(const float f[3], float yaw, fc_quat_t *out) {
  float n = sqrtf(fc_dot(f, f, 3));
  if (!(n > 1e-3f)) {
    fc_quat_from_euler(0.0f, 0.0f, yaw, out);
    return;
  }
  float ch = cosf(0.5f * yaw), sh = sinf(0.5f * yaw);
  float c = ch * ch - sh * sh, s = 2.0f * sh * ch; /* double-angle: two trig calls, not four */
  float inv = -1.0f / n;
  float zx = f[0] * inv, zy = f[1] * inv, zz = f[2] * inv;
  float hx = c * zx + s * zy, hy = -s * zx + c * zy;
  fc_quat_t tilt = {1.0f + zz, -hy, hx, 0.0f};
  fc_quat_t qy = {ch, 0.0f, 0.0f, sh};
  fc_quat_normalize(&tilt);
  fc_quat_mul(&qy, &tilt, out);
}

/* Saturate the horizontal part of v to norm lim. */
static void limit_xy(float *x, float *y, float lim) {
  float n = sqrtf(*x * *x + *y * *y);
  if (n > lim && n > 0.0f) {
    *x *= lim / n;
    *y *= lim / n;
  }
}

/* The position-loop gains of axis i (0, 1 north and east, 2 down): Kp, Kd, Ki, consecutive
 * entries of the parameter table. */
typedef char fc_pos_gains_are_consecutive[
    (FC_P_POS_KD == FC_P_POS_KP + 1 && FC_P_POS_KI == FC_P_POS_KP + 2 &&
     FC_P_Z_KD == FC_P_Z_KP + 1 && FC_P_Z_KI == FC_P_Z_KP + 2) ? 1 : -1];
static const float *pos_gains(const fc_state_t *st, uint8_t i) {
  return &st->params.value[i < 2 ? FC_P_POS_KP : FC_P_Z_KP];
}

void fc_position_control(fc_state_t *st, float dt) {
  const fc_estimator_t *e = &st->est;
  const fc_target_t *t = &st->target;
  float mass = FC_PARAM(st, MASS_KG);
  float v_des[3], acc[3];
  /* Cascaded form of the PD law: v_des = v_ff + (Kp/Kd) e_p, limited, then a = Kd (v_des - v);
   * unlimited it equals a = Kp e_p + Kd (v_ff - v). */
  for (uint8_t i = 0; i < 3; i++) {
    const float *k = pos_gains(st, i);
    float vff = t->use_vel ? t->vel[i] : 0.0f;
    uint8_t use_pos = i < 2 ? t->use_pos_xy : t->use_pos_z;
    float ep = use_pos ? t->pos[i] - e->pos[i] : 0.0f;
    v_des[i] = vff + (k[1] > 0.0f ? k[0] / k[1] : 0.0f) * ep;
  }
  limit_xy(&v_des[0], &v_des[1], FC_PARAM(st, POS_VEL_MAX));
  float z_vel_max = FC_PARAM(st, Z_VEL_MAX);
  v_des[2] = fc_clampf(v_des[2], -z_vel_max, z_vel_max);
  for (uint8_t i = 0; i < 3; i++) {
    const float *k = pos_gains(st, i);
    float ev = v_des[i] - e->vel[i];
    /* integral of the velocity error (PX4's velocity-loop I): removes hover-thrust, wind and
     * attitude-bias offsets without winding up on position steps */
    float lim = i < 2 ? 2.0f : 0.3f * FC_G;
    float *integ = &st->ctl.vel_int[i];
    if (k[2] > 0.0f) *integ = fc_clampf(*integ + k[2] * ev * dt, -lim, lim);
    acc[i] = k[1] * ev + (t->use_acc ? t->acc[i] : 0.0f) + *integ;
  }
  /* never ask for less than 20 % of hover thrust, nor more than 90 % of g upwards */
  acc[2] = fc_clampf(acc[2], -0.9f * FC_G, 0.8f * FC_G);
  if (st->ctl.tilt_deg != FC_PARAM(st, TILT_MAX_DEG)) { /* tanf only when the param changes */
    st->ctl.tilt_deg = FC_PARAM(st, TILT_MAX_DEG);
    st->ctl.tan_tilt = tanf(st->ctl.tilt_deg * FC_DEG2RAD);
  }
  /* Tilt limit on the thrust vector, not on g alone (PX4 ControlMath::limitTilt): F is
   * m (a - g e3), so its tilt is atan(|a_xy| / (g - a_z)). Limiting a_xy to g tan(tilt) let
   * a descent (a_z up to 0.8 g) with a lateral step ask for 74 deg and tumble the vehicle. */
  limit_xy(&acc[0], &acc[1], st->ctl.tan_tilt * (FC_G - acc[2]));
  acc[2] -= FC_G;
  float f[3];
  for (uint8_t i = 0; i < 3; i++) f[i] = mass * acc[i];
  float yaw = st->yaw_free ? fc_quat_yaw(&e->q) : (t->use_yaw ? t->yaw : st->hold_yaw);
  attitude_from_thrust(f, yaw, &st->q_sp);
  st->yaw_rate_sp = (t->use_yaw_rate && !st->yaw_free) ? t->yaw_rate : 0.0f;
  /* collective: the part of F along the current thrust axis (PX4's projection) */
  float zb_now[3];
  fc_quat_zaxis(&e->q, zb_now);
  float thrust = -fc_dot(f, zb_now, 3);
  st->thrust_sp_n = fc_clampf(thrust, 0.0f, 4.0f * FC_AF_T_MAX_N);
}

float fc_lqr_axis(const float k[3], float err, float rate_err, float tau_est) {
  /* u = -K x with x = [theta - theta_sp, omega - omega_sp, tau]: err = theta_sp - theta */
  return k[0] * err - k[1] * rate_err - k[2] * tau_est;
}

/* axis_torque reads the PID and FBL gains as runs of the parameter table */
typedef char fc_pid_gains_are_consecutive[
    (FC_P_PID_RP_I == FC_P_PID_RP_P + 1 && FC_P_PID_RP_D == FC_P_PID_RP_P + 2 &&
     FC_P_PID_Y_I == FC_P_PID_Y_P + 1 && FC_P_PID_Y_D == FC_P_PID_Y_P + 2 &&
     FC_P_FBL_RP_KD == FC_P_FBL_RP_KP + 1 && FC_P_FBL_Y_KD == FC_P_FBL_Y_KP + 1) ? 1 : -1];

/* One axis of the selected controller. Kept out of fc_attitude_control so that its float
 * temporaries do not make that function's stack frame large (on the AVR a frame beyond 63
 * bytes costs extra instructions at every access). The PID and FBL gains are consecutive
 * entries of the parameter table, roll/pitch first, then yaw. */
static float axis_torque(fc_state_t *st, uint8_t ctrl, uint8_t i, float err, float rate_err,
                         float dt) {
  uint8_t yaw = i == 2;
  const float *v = st->params.value;
  if (ctrl == 1) { /* PID on angle, derivative on measured rate (no setpoint kick) */
    const float *k = &v[yaw ? FC_P_PID_Y_P : FC_P_PID_RP_P]; /* P, I, D */
    float imax = v[FC_P_PID_I_MAX];
    float integ = fc_clampf(st->ctl.pid_int[i] + k[1] * err * dt, -imax, imax);
    st->ctl.pid_int[i] = integ;
    return k[0] * err + integ - k[2] * rate_err;
  }
  if (ctrl == 2) { /* FBL: tau = J v + w x (J w), v = Kp e - Kd (w - w_sp) */
    const float *k = &v[yaw ? FC_P_FBL_Y_KP : FC_P_FBL_RP_KP]; /* Kp, Kd */
    return INERTIA[i] * (k[0] * err - k[1] * rate_err);
  }
  const float(*lqr)[3] = v[FC_P_LQR_PRESET] > 0.5f ? LQR_PAPER : LQR_VEG;
  return fc_lqr_axis(lqr[i], err, rate_err, st->ctl.tau_est[i]);
}

void fc_attitude_control(fc_state_t *st, float dt) {
  const float *w = st->est.rate_rad_s;
  /* error rotation in body axes: q_e = q^-1 (x) q_sp, angle vector ~ 2 sign(w) vec(q_e) */
  fc_quat_t qe;
  fc_quat_conj_mul(&st->est.q, &st->q_sp, &qe);
  float sgn = qe.w < 0.0f ? -2.0f : 2.0f;
  float err[3];
  const float *qv = &qe.x; /* the vector part x, y, z */
  for (uint8_t i = 0; i < 3; i++) err[i] = sgn * qv[i];
  if (st->yaw_free) {
    /* reduced attitude: only the thrust axis matters. With z' = the desired body z seen in
     * body axes (third column of R(q_e)), the tilt error is e3 x z' = (-z'_y, z'_x). */
    float z[3];
    fc_quat_zaxis(&qe, z);
    err[0] = -z[1];
    err[1] = z[0];
    err[2] = 0.0f;
  }
  uint8_t ctrl = (uint8_t)FC_PARAM(st, ATT_CTRL);
  float *tau = st->torque_cmd;
  for (uint8_t i = 0; i < 3; i++) {
    float rate_err = w[i] - (i == 2 ? st->yaw_rate_sp : 0.0f);
    tau[i] = axis_torque(st, ctrl, i, err[i], rate_err, dt);
  }
  if (ctrl == 2 || st->yaw_free) { /* gyroscopic term of Euler's J w' + w x (J w) = tau;
                                     * in motor-loss mode the spin makes it large */
    float jw[3], g[3];
    for (uint8_t i = 0; i < 3; i++) jw[i] = INERTIA[i] * w[i];
    fc_cross3(w, jw, g);
    for (uint8_t i = 0; i < 3; i++) tau[i] += g[i];
  }
  if (st->yaw_free) {
    tau[2] = 0.0f;
    /* Spin compensation: in motor-loss mode the body yaws at up to ~25 rad/s, so a torque
     * asked for now arrives after the motor lag with the body turned by w_z T; ask for it
     * in those future axes, v' = R_z(w_z T)^T v (the lag as a pure delay, T = T_m + dt/2:
     * Mueller & D'Andrea 2014 use the spin explicitly in the same way). */
    float phi = w[2] * (FC_AF_MOTOR_TAU_S + FC_SPIN_COMP_EXTRA * dt);
    float c = cosf(phi), s = sinf(phi), tx = tau[0];
    tau[0] = c * tx + s * tau[1];
    tau[1] = -s * tx + c * tau[1];
  }
}

/* Called after mixing: the observer runs the delivered torque through the motor lag
 * (first-order; a = exp(-dt / T_m) by its [1/1] Pade approximant, within 1e-4 at 4 ms / 20 ms,
 * which spares an expf per step on the AVR). */
void fc_control_observe(fc_state_t *st, float dt) {
  float x = dt / FC_AF_MOTOR_TAU_S;
  float a = (2.0f - x) / (2.0f + x);
  for (int i = 0; i < 3; i++) {
    st->ctl.tau_est[i] = a * st->ctl.tau_est[i] + (1.0f - a) * st->torque_out[i];
  }
}
