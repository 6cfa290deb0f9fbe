/*
 * Host HAL: the firmware core as a shared library for the simulator and for tests (ctypes).
 * Same core sources as the AVR build; the UART becomes byte buffers passed in and out, the
 * EEPROM becomes a file.
 */
#ifndef FC_HOST_H
#define FC_HOST_H

#include <stddef.h>
#include <stdint.h>

#include "fc.h"

#define VFC_ABI_VERSION 4

typedef struct {
  fc_state_t st;
  char param_path[256]; /* "" = do not persist */
  uint32_t param_saves;
} vfc_t;

/* Snapshot of internals for tests and the SITL log (never needed to fly). */
typedef struct {
  uint8_t mode, armed, landed, failsafe, att_ok, mixer_saturated;
  int8_t lost_motor;
  uint8_t vision_ok;
  float q[4], rate[3], pos[3], vel[3], acc_bias[3], gyro_bias[3];
  float q_sp[4], thrust_sp_n, torque_cmd[3], torque_out[3], tau_est[3];
  float motor_u[4], motor_thrust_n[4];
  float target_pos[3], target_vel[3];
  uint32_t rx_msgs, rx_errors, rx_unhandled, tx_overflow, bad_targets, bad_vision, cmd_refused;
  uint32_t sat_steps;
  float lift_lp_m_s2; /* the touchdown test's low-passed lift per kg */
  uint16_t landed_steps;
} vfc_debug_t;

int vfc_abi_version(void);
size_t vfc_size(void);
size_t vfc_inputs_size(void);
size_t vfc_debug_size(void);
/* param_path may be NULL or "": no persistence. Returns 1 if parameters were loaded. */
int vfc_init(vfc_t *h, const char *param_path);
/* Feed rx bytes (received before this step), run one step, copy out up to tx_cap bytes.
 * Returns the number of bytes written to tx. */
size_t vfc_step(vfc_t *h, const fc_inputs_t *in, const uint8_t *rx, size_t rx_len,
                fc_outputs_t *out, uint8_t *tx, size_t tx_cap);
void vfc_debug(const vfc_t *h, vfc_debug_t *d);
int vfc_param_get(const vfc_t *h, const char *name, float *value);
int vfc_param_set(vfc_t *h, const char *name, float value);
int vfc_param_count(void);
/* The firmware's LQR law for one axis, for the controller study on the linear model. */
float vfc_lqr_axis(int preset, int axis, float err, float rate_err, float tau_est);
void vfc_lqr_gains(int preset, int axis, float k[3]);
/* One attitude-loop period of the firmware on a given attitude (controller study): sets the
 * estimate (q, body rates), the setpoint q_sp and the collective, runs the selected
 * attitude controller, the mixer and the delivered-torque observer, exactly as fc_step
 * does, and returns torque_cmd[3], torque_out[3], motor_u[4], saturated (11 floats). The
 * controller's state (PID integrators, LQR observer) persists between calls. */
void vfc_attitude_probe(vfc_t *h, const float q[4], const float rate[3], const float q_sp[4],
                        float thrust_n, float dt, float out[11]);

#endif
