/*
 * State estimation: attitude (Mahony complementary filter), position/velocity (IMU-driven
 * prediction corrected by vision with latency compensation), altitude (baro + vision).
 */
#include <string.h>

#include "fc.h"

#define FC_G FC_AF_GRAVITY_M_S2
#define ACCEL_GATE 0.25f          /* accel correction only when |a| within 25 % of g */
#define ATT_SETTLE_STEPS FC_LOOP_HZ  /* 1 s: gyro bias learnt at rest first */
#define REST_BIAS_TAU_S 0.3f        /* gyro calibration at rest: low-pass time constant */
#define REST_RATE_MAX 0.1f          /* rad/s: still enough to learn the gyro bias */
#define VISION_BIAS_K 0.5f          /* gyro-bias gain on the vision attitude error */
#define ALIGN_BOOST_STEPS (2 * FC_LOOP_HZ) /* faster Mahony gain for the first 2 s */
#define BARO_M_PER_PA 0.0843f     /* dh/dp near sea level: 1 / (rho g), rho = 1.21 kg/m^3 */
#define BARO_BIAS_K 0.002f        /* per step: baro follows vision slowly */
#define AHRS_FLIGHT_SCALE 0.1f /* accel weight in flight without vision attitude */
#define VISION_ATT_FRESH_US 300000u
#define VISION_ATT_MAX_AGE_S 0.2f /* older than this: carried 0.2 s (a stamp gone wrong) */
#define HIST_DT_US (1000000u / FC_LOOP_HZ * FC_POS_HIST_STEPS)

float fc_estimator_baro_alt_m(float pa) { return (101325.0f - pa) * BARO_M_PER_PA; }

uint8_t fc_vision_fresh(const fc_state_t *st) {
  return st->est.vision_seen &&
         FC_ELAPSED(st->now_us, st->est.vision_t_us) < FC_SEC_US(FC_PARAM(st, VIS_TIMEOUT_S));
}

void fc_estimator_reset(fc_state_t *st) {
  fc_estimator_t *e = &st->est;
  memset(e, 0, sizeof(*e));
  e->q.w = 1.0f;
}

static void align_from_accel(fc_estimator_t *e, const float a[3]) {
  /* At rest the accelerometer reads R^T (0, 0, -g): roll = atan2(-ay, -az),
   * pitch = atan2(ax, sqrt(ay^2 + az^2)). */
  float roll = atan2f(-a[1], -a[2]);
  float pitch = atan2f(a[0], sqrtf(a[1] * a[1] + a[2] * a[2]));
  fc_quat_from_euler(roll, pitch, 0.0f, &e->q);
}

/* Mahony, Hamel & Pflimlin (2008), "Nonlinear complementary filters on the special
 * orthogonal group", explicit complementary filter with bias estimation (eq. 32):
 * omega = gyro - b + Kp * (m x v),  b' = -Ki * (m x v), with v = R^T e3 the estimated and
 * m = -a/|a| the measured "down" direction in body axes. */
/* corr = m x v with v = R^T e3 the estimated and m = -a/|a| the measured "down" in body
 * axes (R^T e3 = R(q^-1) e3). */
static void accel_correction(const fc_quat_t *q, const float a[3], float an, float corr[3]) {
  fc_quat_t qc = {q->w, -q->x, -q->y, -q->z};
  float v[3], m[3];
  fc_quat_zaxis(&qc, v);
  float inv = -1.0f / an;
  for (uint8_t i = 0; i < 3; i++) m[i] = a[i] * inv;
  fc_cross3(m, v, corr);
}

static uint8_t at_rest(const fc_state_t *st, const float g[3], uint8_t accel_ok) {
  if (st->armed || !accel_ok) return 0;
  for (uint8_t i = 0; i < 3; i++)
    if (!(fc_absf(g[i]) < REST_RATE_MAX)) return 0;
  return 1;
}

static void attitude_step(fc_state_t *st, const fc_inputs_t *in, float dt) {
  fc_estimator_t *e = &st->est;
  const float *a = in->accel_m_s2;
  float an = sqrtf(fc_dot(a, a, 3));
  float corr[3] = {0, 0, 0};
  uint8_t accel_ok = fc_finitef(an) && fc_absf(an - FC_G) < ACCEL_GATE * FC_G;
  if (e->att_settle == 0) {
    if (!accel_ok) return;
    align_from_accel(e, a);
  }
  if (accel_ok) accel_correction(&e->q, a, an, corr);
  /* A multirotor's accelerometer measures mostly thrust (body z) whatever the tilt, so in
   * flight gravity is a poor reference: while the vehicle accelerates sideways it reads
   * "level" and would pull the estimate (and, through the bias integrator, the gyro bias)
   * off the true tilt. In flight its weight drops, and to zero while vision gives roll and
   * pitch, which then carry the tilt (measured: a 5 deg STABILIZED step crept to 5.4 deg
   * in 1.5 s with the accelerometer in, stayed at 5.0 deg without it). */
  float kp = FC_PARAM(st, AHRS_KP);
  float ki = FC_PARAM(st, AHRS_KI);
  if (e->att_settle < ALIGN_BOOST_STEPS) kp *= 5.0f;
  if (st->armed && !st->landed) {
    uint8_t vision_tilt = e->vision_seen &&
                          FC_ELAPSED(st->now_us, e->vision_att_t_us) < VISION_ATT_FRESH_US;
    kp = vision_tilt ? 0.0f : kp * AHRS_FLIGHT_SCALE;
    if (vision_tilt) ki = 0.0f;
  }
  const float *g = in->gyro_rad_s;
  uint8_t rest = at_rest(st, g, accel_ok);
  float half_angle[3];
  for (uint8_t i = 0; i < 3; i++) {
    float *b = &e->gyro_bias[i];
    if (rest) { /* standing still: the gyro reads its bias (PX4's gyro calibration) */
      *b += (g[i] - *b) * (dt / REST_BIAS_TAU_S);
    } else {
      *b = fc_clampf(*b - ki * corr[i] * dt, -0.2f, 0.2f);
    }
    e->rate_rad_s[i] = g[i] - *b;
    /* q <- q (x) (1, w dt / 2): first-order integration of q' = 1/2 q (x) (0, w) */
    half_angle[i] = 0.5f * dt * (e->rate_rad_s[i] + kp * corr[i]);
  }
  fc_quat_t dq = {1.0f, half_angle[0], half_angle[1], half_angle[2]};
  fc_quat_mul(&e->q, &dq, &e->q);
  fc_quat_normalize(&e->q);
  if (e->att_settle < 0xFFFF) e->att_settle++;
  e->att_ok = e->att_settle > ATT_SETTLE_STEPS;
}

/* time constant of lift_lp_m_s2: long enough to smooth the touchdown's bounces */
#define LIFT_LP_S 0.1f

static void translation_step(fc_state_t *st, const fc_inputs_t *in, float dt) {
  fc_estimator_t *e = &st->est;
  float f_ned[3];
  fc_quat_rotate(&e->q, in->accel_m_s2, f_ned);
  /* first-order low-pass, alpha = dt / (tau + dt), of the vertical (NED) specific force: a
   * body resting tilted on the floor still reads 1 g there, where its body z reads g cos(tilt)
   * (0.89 g at the 27 deg a three-rotor touchdown left it at) */
  e->lift_lp_m_s2 += dt / (LIFT_LP_S + dt) * (-f_ned[2] - e->lift_lp_m_s2);
  /* a = R f + g (NED: gravity is +z) */
  f_ned[2] += FC_G;
  for (int i = 0; i < 3; i++) {
    float acc = f_ned[i] - e->acc_bias[i];
    e->acc_ned[i] = acc;
    e->pos[i] += e->vel[i] * dt + 0.5f * acc * dt * dt;
    e->vel[i] += acc * dt;
  }
  if (++e->hist_div >= FC_POS_HIST_STEPS) {
    e->hist_div = 0;
    e->hist_head = (uint8_t)((e->hist_head + 1) % FC_POS_HIST);
    memcpy(e->pos_hist[e->hist_head], e->pos, sizeof(e->pos));
    e->hist_t_us = st->now_us;
    if (e->hist_count < FC_POS_HIST) e->hist_count++;
  }
}

static void baro_step(fc_state_t *st, const fc_inputs_t *in) {
  fc_estimator_t *e = &st->est;
  if (!in->baro_ok || !fc_finitef(in->baro_pa) || in->baro_pa < 30000.0f) return;
  float alt = fc_estimator_baro_alt_m(in->baro_pa);
  if (!e->baro_init) {
    e->baro_alt0_m = alt;
    e->baro_bias_m = 0.0f;
    e->baro_init = 1;
  }
  float z_baro = -(alt - e->baro_alt0_m) - e->baro_bias_m;
  if (fc_vision_fresh(st)) {
    /* vision owns z; the baro's offset follows it so a later vision loss does not jump */
    e->baro_bias_m += BARO_BIAS_K * (z_baro - e->pos[2]);
    e->baro_sync = 1;
  } else {
    /* alpha-beta update every step; beta = alpha^2 / (2 - alpha) (Kalata 1984) */
    float k = FC_PARAM(st, EST_BARO_K);
    float innov = z_baro - e->pos[2];
    e->pos[2] += k * innov;
    e->vel[2] += (k * k / (2.0f - k)) * (float)FC_LOOP_HZ * innov;
  }
}

void fc_estimator_step(fc_state_t *st, const fc_inputs_t *in, float dt) {
  if (in->imu_ok) {
    attitude_step(st, in, dt);
    if (st->est.att_ok) translation_step(st, in, dt);
  }
  baro_step(st, in);
}

/* vision_correct reads its three gains as a run of the parameter table */
typedef char fc_vision_gains_are_consecutive[
    (FC_P_EST_VIS_KV == FC_P_EST_VIS_KP + 1 && FC_P_EST_VIS_KB == FC_P_EST_VIS_KP + 2) ? 1 : -1];

static void shift_history(fc_estimator_t *e, const float d[3]) {
  for (uint8_t k = 0; k < FC_POS_HIST; k++)
    for (uint8_t i = 0; i < 3; i++) e->pos_hist[k][i] += d[i];
}

/* First fix, or VIO restarted its map (new reset_counter): take the position whole and, on a
 * reset, move the setpoints by the same jump so that the vehicle does not move. */
static void vision_reanchor(fc_state_t *st, const float pos[3], uint8_t reset) {
  fc_estimator_t *e = &st->est;
  float d[3];
  for (uint8_t i = 0; i < 3; i++) {
    d[i] = pos[i] - e->pos[i];
    e->pos[i] = pos[i];
  }
  shift_history(e, d);
  if (reset) {
    for (uint8_t i = 0; i < 3; i++) {
      st->target.pos[i] += d[i];
      st->hold_pos[i] += d[i];
    }
    st->takeoff_alt_m += d[2];
    fc_statustext(st, 4 /* WARNING */, FC_TEXT_VISION_RESET);
  } else {
    memset(e->vel, 0, sizeof(e->vel));
  }
}

/* Latency compensation: the measurement is compared with the estimate we had at its
 * timestamp (kept in pos_hist every 20 ms), and the correction is applied now to the
 * current state and to the stored history (so later, older measurements are not corrected
 * twice). Per-update gains form an alpha-beta-gamma filter (Kalata 1984) on each axis. */
static void vision_correct(fc_state_t *st, fc_time_t t_meas, const float pos[3]) {
  fc_estimator_t *e = &st->est;
  const float *ref = e->pos;
  if (e->hist_count > 0 && FC_TDIFF(e->hist_t_us, t_meas) > (int32_t)(HIST_DT_US / 2)) {
    uint32_t back = (FC_ELAPSED(e->hist_t_us, t_meas) + HIST_DT_US / 2) / HIST_DT_US;
    if (back >= e->hist_count) back = e->hist_count - 1;
    ref = e->pos_hist[(e->hist_head + FC_POS_HIST - (uint8_t)back) % FC_POS_HIST];
  }
  const float *k = &st->params.value[FC_P_EST_VIS_KP]; /* KP, KV, KB */
  float innov[3], dp[3];
  for (uint8_t i = 0; i < 3; i++) innov[i] = pos[i] - ref[i];
  for (uint8_t i = 0; i < 3; i++) {
    dp[i] = k[0] * innov[i];
    e->pos[i] += dp[i];
    e->vel[i] += k[1] * innov[i];
    e->acc_bias[i] = fc_clampf(e->acc_bias[i] - k[2] * innov[i], -1.0f, 1.0f);
  }
  shift_history(e, dp);
}

/* Attitude from vision (VIO knows gravity from its own IMU model, and heading from the map):
 * rotate the estimate toward it by `frac` (the whole heading on a first fix or reset, tilt
 * then stays with the IMU); err = 2 vec(q^-1 (x) q_vis) also drives the gyro-bias estimate. */
static void vision_attitude(fc_estimator_t *e, const float att[2], float yaw, float frac,
                            uint8_t whole_heading, float dt_s, float age_s) {
  fc_quat_t qv;
  if (whole_heading) {
    float r0, p0, y0;
    fc_quat_to_euler(&e->q, &r0, &p0, &y0);
    fc_quat_from_euler(r0, p0, yaw, &qv);
  } else {
    fc_quat_from_euler(att[0], att[1], yaw, &qv);
    /* The attitude is age_s old (its frame's time): carry it to now with the body rate,
     * q_now = q_vis (x) exp(w age / 2), w held over the age. Without it a motor-loss spin
     * (19 rad/s) against VIO estimates 50 ms old pulled the heading 0.87 rad behind the
     * truth, and the position loop, steering in axes turned by that much, swung the
     * three-rotor descent +-0.5 m (veg demo --fault motor=3,at=26). */
    const float *w = e->rate_rad_s;
    float wn = sqrtf(fc_dot(w, w, 3));
    if (wn > 1e-3f) {
      float h = 0.5f * wn * age_s, k = sinf(h) / wn;
      fc_quat_t dq = {cosf(h), k * w[0], k * w[1], k * w[2]};
      fc_quat_mul(&qv, &dq, &qv);
    }
  }
  fc_quat_t qe;
  fc_quat_conj_mul(&e->q, &qv, &qe);
  float sgn = qe.w < 0.0f ? 1.0f : -1.0f; /* -sign: the bias moves against the error */
  const float *v = &qe.x; /* the vector part x, y, z */
  fc_quat_t dq = {1.0f, 0.0f, 0.0f, 0.0f};
  float *dv = &dq.x;
  for (uint8_t i = 0; i < 3; i++) {
    dv[i] = -sgn * frac * v[i];
    if (!whole_heading) /* Mahony's I term on the vision error */
      e->gyro_bias[i] =
          fc_clampf(e->gyro_bias[i] + 2.0f * VISION_BIAS_K * sgn * v[i] * dt_s, -0.2f, 0.2f);
  }
  fc_quat_mul(&e->q, &dq, &e->q);
  fc_quat_normalize(&e->q);
}

void fc_estimator_vision(fc_state_t *st, fc_time_t stamp_us, const float pos[3],
                         const float att[2], float yaw, uint8_t reset_counter) {
  fc_estimator_t *e = &st->est;
  float dt_s = e->vision_seen ? (float)FC_ELAPSED(st->now_us, e->vision_t_us) * 1e-6f : 0.0f;
  uint8_t first = !e->vision_seen;
  uint8_t reset = e->vision_seen && reset_counter != e->vision_reset_counter;
  /* when the measurement was taken: its stamp less the extra lag (EST_VIS_LAG_MS) */
  fc_time_t t_meas = stamp_us - (fc_time_t)(FC_PARAM(st, EST_VIS_LAG_MS) * 1000.0f);
  if (first || reset) {
    vision_reanchor(st, pos, reset);
  } else {
    vision_correct(st, t_meas, pos);
  }
  if (fc_finitef(yaw) && fc_finitef(att[0]) && fc_finitef(att[1])) {
    float frac = (first || reset) ? 1.0f : fc_clampf(FC_PARAM(st, AHRS_YAW_K) * dt_s, 0.0f, 1.0f);
    float age_s = fc_clampf((float)FC_TDIFF(st->now_us, t_meas) * 1e-6f, 0.0f,
                            VISION_ATT_MAX_AGE_S);
    vision_attitude(e, att, yaw, frac, first || reset, dt_s, age_s);
    e->vision_att_t_us = st->now_us;
  }
  e->vision_reset_counter = reset_counter;
  e->vision_seen = 1;
  e->vision_t_us = st->now_us;
}
