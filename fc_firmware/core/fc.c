/* The flight-controller step: estimator -> modes/failsafes -> control -> mixer -> telemetry. */
#include <string.h>

#include "fc.h"

/* Profiling hook: the cycle bench defines it to write a port the simulator watches. */
#ifndef FC_PROFILE_MARK
#define FC_PROFILE_MARK(n) ((void)0)
#endif

void fc_init(fc_state_t *st, const fc_params_t *params_or_null) {
  memset(st, 0, sizeof(*st));
  if (params_or_null) {
    st->params = *params_or_null;
  } else {
    fc_params_defaults(&st->params);
  }
  fc_estimator_reset(st);
  fc_control_reset(st);
  st->mode = FC_MODE_HOLD;
  st->lost_motor = -1;
  st->landed = 1;
  st->q_sp.w = 1.0f;
  st->param_send_index = FC_PARAM_COUNT;
  /* stagger the telemetry streams so that they do not all fall on the same step */
  for (int i = 0; i < 6; i++) st->sched_s[i] = 0.13f * (float)i; /* in periods */
}

/* Move the clock forward (never back), counting 32-bit wraps for the 64-bit stamps. */
static void advance_now(fc_state_t *st, fc_time_t t_us) {
  if (FC_TDIFF(t_us, st->now_us) <= 0) return;
  if (t_us < st->now_us) st->now_wraps++;
  st->now_us = t_us;
}

void fc_rx_byte(fc_state_t *st, uint8_t byte, fc_time_t t_us) {
  advance_now(st, t_us);
  fc_mavlink_handle_byte(st, byte);
}

void fc_step(fc_state_t *st, const fc_inputs_t *in, fc_outputs_t *out) {
  const float nominal = 1.0f / (float)FC_LOOP_HZ;
  float dt = nominal;
  if (st->step_count == 0) {
    st->boot_us = in->t_us;
    st->now_us = in->t_us;
  } else {
    fc_time_t step_us = FC_ELAPSED(in->t_us, st->last_step_us);
    /* a late or early step is integrated with its true length, within reason */
    dt = fc_clampf((float)step_us * 1e-6f, 0.25f * nominal, 4.0f * nominal);
    uint32_t frac = (uint32_t)st->ms_frac_us + step_us;
    st->boot_ms += frac / 1000u;
    st->ms_frac_us = (uint16_t)(frac % 1000u);
  }
  st->step_count++;
  st->last_step_us = in->t_us;
  advance_now(st, in->t_us);

  if (in->battery_ok) {
    st->battery_v = in->battery_v;
    st->battery_a = in->battery_a;
  }
  if (in->baro_ok) st->baro_pa = in->baro_pa;
  st->esc_rpm_ok = in->esc_ok;
  if (in->esc_ok) memcpy(st->esc_rpm, in->esc_rpm, sizeof(st->esc_rpm));

  fc_estimator_step(st, in, dt);
  FC_PROFILE_MARK(2);
  fc_modes_step(st, in, dt);
  FC_PROFILE_MARK(3);
  if (st->armed) {
    fc_mix(st);
    fc_control_observe(st, dt);
  } else {
    memset(st->motor_u, 0, sizeof(st->motor_u));
    memset(st->motor_thrust_n, 0, sizeof(st->motor_thrust_n));
    memset(st->torque_out, 0, sizeof(st->torque_out));
  }
  for (int i = 0; i < FC_MOTORS; i++) {
    out->motor[i] = st->motor_u[i];
    out->pwm_us[i] = fc_pwm_us(st->motor_u[i]);
  }
  out->armed = st->armed;
  out->params_dirty = st->params_dirty;
  st->params_dirty = 0;
  FC_PROFILE_MARK(4);
  fc_mavlink_telemetry(st, in, dt);
}
