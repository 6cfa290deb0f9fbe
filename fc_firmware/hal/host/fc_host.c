/* Host HAL implementation (see fc_host.h). */
#include "fc_host.h"

#include <stdio.h>
#include <string.h>

int vfc_abi_version(void) { return VFC_ABI_VERSION; }
size_t vfc_size(void) { return sizeof(vfc_t); }
size_t vfc_inputs_size(void) { return sizeof(fc_inputs_t); }
size_t vfc_debug_size(void) { return sizeof(vfc_debug_t); }
int vfc_param_count(void) { return FC_PARAM_COUNT; }

static int load(vfc_t *h) {
  if (!h->param_path[0]) return 0;
  FILE *f = fopen(h->param_path, "rb");
  if (!f) return 0;
  uint8_t blob[FC_PARAM_STORE_BYTES];
  size_t n = fread(blob, 1, sizeof(blob), f);
  fclose(f);
  if (n != sizeof(blob)) return 0;
  fc_params_t p;
  if (fc_params_deserialize(&p, blob) != 0) return 0;
  h->st.params = p;
  return 1;
}

static void save(vfc_t *h) {
  if (!h->param_path[0]) return;
  uint8_t blob[FC_PARAM_STORE_BYTES];
  fc_params_serialize(&h->st.params, blob);
  char tmp[sizeof(h->param_path) + 8];
  snprintf(tmp, sizeof(tmp), "%s.tmp", h->param_path);
  FILE *f = fopen(tmp, "wb");
  if (!f) return;
  size_t n = fwrite(blob, 1, sizeof(blob), f);
  int ok = fclose(f) == 0 && n == sizeof(blob);
  if (ok && rename(tmp, h->param_path) == 0) h->param_saves++; /* atomic replace */
}

int vfc_init(vfc_t *h, const char *param_path) {
  memset(h, 0, sizeof(*h));
  fc_init(&h->st, NULL);
  if (param_path) {
    strncpy(h->param_path, param_path, sizeof(h->param_path) - 1);
  }
  return load(h);
}

size_t vfc_step(vfc_t *h, const fc_inputs_t *in, const uint8_t *rx, size_t rx_len,
                fc_outputs_t *out, uint8_t *tx, size_t tx_cap) {
  for (size_t i = 0; i < rx_len; i++) fc_rx_byte(&h->st, rx[i], in->t_us);
  fc_step(&h->st, in, out);
  if (out->params_dirty) save(h);
  size_t n = 0;
  while (n < tx_cap && fc_tx_pop(&h->st, &tx[n])) n++;
  return n;
}

void vfc_debug(const vfc_t *h, vfc_debug_t *d) {
  const fc_state_t *s = &h->st;
  memset(d, 0, sizeof(*d));
  d->mode = s->mode;
  d->armed = s->armed;
  d->landed = s->landed;
  d->failsafe = s->failsafe;
  d->att_ok = s->est.att_ok;
  d->mixer_saturated = s->mixer_saturated;
  d->lost_motor = s->lost_motor;
  d->vision_ok = s->est.vision_seen && FC_ELAPSED(s->now_us, s->est.vision_t_us) <
                                           FC_SEC_US(s->params.value[FC_P_VIS_TIMEOUT_S]);
  float q[4] = {s->est.q.w, s->est.q.x, s->est.q.y, s->est.q.z};
  float qs[4] = {s->q_sp.w, s->q_sp.x, s->q_sp.y, s->q_sp.z};
  memcpy(d->q, q, sizeof(q));
  memcpy(d->q_sp, qs, sizeof(qs));
  memcpy(d->rate, s->est.rate_rad_s, sizeof(d->rate));
  memcpy(d->pos, s->est.pos, sizeof(d->pos));
  memcpy(d->vel, s->est.vel, sizeof(d->vel));
  memcpy(d->acc_bias, s->est.acc_bias, sizeof(d->acc_bias));
  memcpy(d->gyro_bias, s->est.gyro_bias, sizeof(d->gyro_bias));
  d->thrust_sp_n = s->thrust_sp_n;
  memcpy(d->torque_cmd, s->torque_cmd, sizeof(d->torque_cmd));
  memcpy(d->torque_out, s->torque_out, sizeof(d->torque_out));
  memcpy(d->tau_est, s->ctl.tau_est, sizeof(d->tau_est));
  memcpy(d->motor_u, s->motor_u, sizeof(d->motor_u));
  memcpy(d->motor_thrust_n, s->motor_thrust_n, sizeof(d->motor_thrust_n));
  memcpy(d->target_pos, s->target.pos, sizeof(d->target_pos));
  memcpy(d->target_vel, s->target.vel, sizeof(d->target_vel));
  d->rx_msgs = s->counters.rx_msgs;
  d->rx_errors = s->counters.rx_errors;
  d->rx_unhandled = s->counters.rx_unhandled;
  d->tx_overflow = s->counters.tx_overflow;
  d->bad_targets = s->counters.bad_targets;
  d->bad_vision = s->counters.bad_vision;
  d->cmd_refused = s->counters.cmd_refused;
  d->sat_steps = s->sat_steps;
  d->lift_lp_m_s2 = s->est.lift_lp_m_s2;
  d->landed_steps = s->landed_steps;
}

int vfc_param_get(const vfc_t *h, const char *name, float *value) {
  int i = fc_params_find(name);
  if (i < 0) return -1;
  *value = h->st.params.value[i];
  return 0;
}

int vfc_param_set(vfc_t *h, const char *name, float value) {
  return fc_params_set(&h->st.params, fc_params_find(name), value);
}

static const float HOST_LQR[2][3][3] = {
    {FC_LQR_VEG_ROLL, FC_LQR_VEG_PITCH, FC_LQR_VEG_YAW},
    {FC_LQR_PAPER_ROLL, FC_LQR_PAPER_PITCH, FC_LQR_PAPER_YAW},
};

void vfc_lqr_gains(int preset, int axis, float k[3]) {
  memcpy(k, HOST_LQR[preset ? 1 : 0][axis < 0 ? 0 : (axis > 2 ? 2 : axis)], 3 * sizeof(float));
}

void vfc_attitude_probe(vfc_t *h, const float q[4], const float rate[3], const float q_sp[4],
                        float thrust_n, float dt, float out[11]) {
  fc_state_t *st = &h->st;
  st->est.q.w = q[0];
  st->est.q.x = q[1];
  st->est.q.y = q[2];
  st->est.q.z = q[3];
  memcpy(st->est.rate_rad_s, rate, 3 * sizeof(float));
  st->q_sp.w = q_sp[0];
  st->q_sp.x = q_sp[1];
  st->q_sp.y = q_sp[2];
  st->q_sp.z = q_sp[3];
  st->thrust_sp_n = thrust_n;
  st->yaw_rate_sp = 0.0f;
  st->yaw_free = 0;
  fc_attitude_control(st, dt);
  fc_mix(st);
  fc_control_observe(st, dt);
  memcpy(out, st->torque_cmd, 3 * sizeof(float));
  memcpy(out + 3, st->torque_out, 3 * sizeof(float));
  memcpy(out + 6, st->motor_u, 4 * sizeof(float));
  out[10] = (float)st->mixer_saturated;
}

float vfc_lqr_axis(int preset, int axis, float err, float rate_err, float tau_est) {
  float k[3];
  vfc_lqr_gains(preset, axis, k);
  return fc_lqr_axis(k, err, rate_err, tau_est);
}
