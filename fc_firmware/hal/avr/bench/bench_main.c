/*
 * Cycle benchmark firmware: the real core stepped in flight with synthetic sensors, each
 * fc_step bracketed by writes to GPIOR0 (1 before, 0 after) that the simavr harness
 * watches to count cycles. Phases: 0 = disarmed (estimator + telemetry), then armed in HOLD
 * with vision (estimator + position + attitude + mixer + telemetry); the controller is
 * switched LQR -> PID -> FBL+PD every 200 steps, and GPIOR1 tells the harness which.
 */
#include <avr/io.h>

#include "fc.h"

static fc_state_t st;

int main(void) {
  fc_init(&st, 0);
  fc_inputs_t in;
  fc_outputs_t out;
  for (uint8_t i = 0; i < 3; i++) {
    in.gyro_rad_s[i] = 0.001f * (float)(i + 1);
    in.accel_m_s2[i] = 0.0f;
  }
  in.accel_m_s2[2] = -9.81f;
  in.baro_pa = 101300.0f;
  in.battery_v = 12.1f;
  in.battery_a = 10.0f;
  in.imu_ok = in.battery_ok = 1;
  in.esc_ok = 0;
  for (uint16_t k = 0; k < 1000; k++) {
    in.t_us = (1000000u / FC_LOOP_HZ) * (uint32_t)(k + 1);
    in.baro_ok = (k % 2) == 0; /* 50 Hz */
    in.gyro_rad_s[0] = 0.002f * (float)((int16_t)(k % 7) - 3);
    if (k == 300) { /* take off: armed, flying, with a vision fix */
      float pos[3] = {0.0f, 0.0f, -1.0f}, att[2] = {0.0f, 0.0f};
      fc_estimator_vision(&st, in.t_us, pos, att, 0.0f, 0);
      fc_arm(&st, 1);
      st.landed = 0;
    }
    if (k > 300 && (k % 10) == 0) { /* 10 Hz vision updates */
      float pos[3] = {0.01f, -0.02f, -1.0f}, att[2] = {0.0f, 0.0f};
      fc_estimator_vision(&st, in.t_us - 30000u, pos, att, 0.01f, 0);
    }
    st.params.value[FC_P_ATT_CTRL] = (float)((k / 200) % 3);
    GPIOR1 = (uint8_t)((k < 300 ? 0x10 : 0x20) | ((k / 200) % 3));
    GPIOR0 = 1;
    fc_step(&st, &in, &out);
    GPIOR0 = 0;
    uint8_t b;
    while (fc_tx_pop(&st, &b)) { /* drain as the UART would */
    }
  }
  GPIOR2 = 0xAA; /* done */
  for (;;) {
  }
}
