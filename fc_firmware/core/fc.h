/*
 * Veg flight-controller core: one state struct, one step function, time passed in.
 *
 *   fc_init(&st, params_or_NULL)
 *   loop at FC_LOOP_HZ:   fc_rx_byte(&st, byte, t_us) for every received UART byte
 *                         fc_step(&st, &inputs, &outputs)          (inputs carry t_us)
 *                         send fc_tx_pop() bytes on the UART
 *
 * Frames: NED world, FRD body, quaternions w-x-y-z, SI units (DESIGN.md §5). Motors are
 * numbered 0..3 as PX4/ArduPilot quad-X 1..4: 0 front-right (CCW), 1 rear-left (CCW),
 * 2 front-left (CW), 3 rear-right (CW), seen from above.
 */
#ifndef FC_H
#define FC_H

#include <stdint.h>

#include "fc_mav.h"
#include "fc_params.h"
#include "fc_platform.h"
#include "fc_util.h"

#define FC_MOTORS 4
/* Microseconds since boot, 32-bit: wraps after 71.6 min; every interval is computed as an
 * unsigned difference, which is right across the wrap (AVR: 64-bit arithmetic costs flash). */
typedef uint32_t fc_time_t;
#define FC_ELAPSED(now, then) ((fc_time_t)((now) - (then)))
/* signed difference a - b, for ordering two nearby times */
#define FC_TDIFF(a, b) ((int32_t)((fc_time_t)((a) - (b))))
#define FC_SEC_US(s) ((fc_time_t)((s) * 1e6f))
#define FC_COMP_ID 1 /* MAV_COMP_ID_AUTOPILOT1 */
#define FC_POS_HIST 8 /* past position estimates kept for vision latency compensation */
#define FC_POS_HIST_STEPS (FC_LOOP_HZ / 50) /* steps between history entries: 20 ms */
/* Touchdown evidence held this long is ground contact (PX4's land detector stage before
 * "landed"): the mixer then stops raising the collective to keep attitude authority. */
#define FC_GROUND_CONTACT_STEPS (FC_LOOP_HZ / 10)
/* ... and stays ground contact this long after the evidence stops (hysteresis, as PX4's land
 * detector holds its states): a vehicle bouncing on the floor loses the evidence for a few
 * steps per bounce, and each loss let the mixer raise the collective again into a hop */
#define FC_GROUND_CONTACT_HOLD_STEPS (FC_LOOP_HZ * 3 / 10)

/* Flight modes (PX4 main/sub-mode encoding is used on the wire; see fc_mavlink.c). */
typedef enum {
  FC_MODE_STABILIZED = 0, /* attitude from MANUAL_CONTROL sticks */
  FC_MODE_ALTCTL,         /* altitude hold, sticks set tilt */
  FC_MODE_POSCTL,         /* position hold, sticks nudge */
  FC_MODE_OFFBOARD,       /* follow SET_POSITION_TARGET_LOCAL_NED */
  FC_MODE_MISSION,        /* same as OFFBOARD; the companion's executor drives targets */
  FC_MODE_HOLD,           /* AUTO.LOITER: hold current position */
  FC_MODE_TAKEOFF,
  FC_MODE_LAND,
  FC_MODE_RTL,
  FC_MODE_MOTOR_LOSS, /* FDI emergency: three rotors, yaw free, controlled descent */
  FC_MODE_COUNT
} fc_mode_t;

/* Failsafe and health bits (fc_state_t.failsafe). */
#define FC_FS_COMPANION_LOST 0x01u
#define FC_FS_VISION_LOST 0x02u
#define FC_FS_BATTERY_LOW 0x04u
#define FC_FS_MOTOR_LOSS 0x08u
#define FC_FS_IMU_LOST 0x10u

/* What the HAL hands the core each step. */
typedef struct {
  fc_time_t t_us;             /* monotonic time since boot (wraps after 71 min) */
  float gyro_rad_s[3];        /* FRD body rates */
  float accel_m_s2[3];        /* FRD specific force (reads -g on z when level at rest) */
  float baro_pa;              /* static pressure */
  float battery_v, battery_a; /* pack voltage and current */
  float esc_rpm[FC_MOTORS];   /* ESC telemetry (mechanical rpm) */
  uint8_t imu_ok, baro_ok, battery_ok, esc_ok;
} fc_inputs_t;

/* What the core asks of the HAL each step. */
typedef struct {
  float motor[FC_MOTORS];      /* 0..1 normalised rotor-speed command (w = u * w_max) */
  uint16_t pwm_us[FC_MOTORS];  /* the same as 1000..2000 us ESC pulses */
  uint8_t armed;
  uint8_t params_dirty;        /* HAL should persist fc_params_serialize() */
} fc_outputs_t;

typedef struct {
  /* attitude estimate */
  fc_quat_t q;
  float gyro_bias[3];
  float rate_rad_s[3]; /* bias-corrected body rates */
  uint8_t att_ok;
  uint16_t att_settle; /* steps since init with a sane accel */
  /* translational estimate (NED) */
  float pos[3], vel[3], acc_bias[3];
  float acc_ned[3]; /* last specific-force-derived acceleration */
  float lift_lp_m_s2; /* vertical specific force (-z NED), low-passed: what carries the body up, per kg */
  float pos_hist[FC_POS_HIST][3];
  uint8_t hist_head, hist_count, hist_div;
  fc_time_t hist_t_us;
  float baro_alt0_m, baro_bias_m;
  uint8_t baro_init, baro_sync;
  fc_time_t vision_t_us;   /* FC time of the last accepted vision update (arrival) */
  uint8_t vision_reset_counter;
  uint8_t vision_seen;
  float vision_yaw;
  uint8_t vision_yaw_fresh;
  fc_time_t vision_att_t_us; /* last vision update that carried roll and pitch */
} fc_estimator_t;

typedef struct {
  float pid_int[3];
  float tau_est[3]; /* delivered torque, via the motor lag model (LQR observer) */
  float vel_int[3]; /* velocity-loop integrals, north, east, down [m/s2] */
  float tilt_deg, tan_tilt; /* cached tan(TILT_MAX_DEG) */
  uint8_t pos_div;          /* position loop decimation counter */
} fc_control_t;

typedef struct {
  /* setpoints in NED; flags say which parts are valid */
  float pos[3], vel[3], acc[3];
  float yaw, yaw_rate;
  uint8_t use_pos_xy, use_pos_z, use_vel, use_acc, use_yaw, use_yaw_rate;
  fc_time_t t_us; /* when the companion last sent a target */
} fc_target_t;

#if FC_TX_RING_SIZE <= 256u
typedef uint8_t fc_ring_idx_t; /* single-byte: an AVR ISR reads it atomically */
#else
typedef uint16_t fc_ring_idx_t;
#endif
typedef struct {
  /* head: the core writes, tail: the HAL (or its UART ISR) reads; holds SIZE-1 bytes */
  volatile fc_ring_idx_t head, tail;
  uint8_t buf[FC_TX_RING_SIZE];
} fc_tx_ring_t;

typedef struct {
  uint32_t rx_msgs, rx_errors, rx_unhandled, tx_overflow, bad_targets, bad_vision, cmd_refused;
} fc_counters_t;

typedef struct {
  mavlink_message_t msg; /* frame being parsed (and, when complete, the received message) */
  mavlink_status_t status;
} fc_mav_rx_t;

typedef struct fc_state {
  /* hot, small fields first: on the AVR a field within 63 bytes of the pointer is one LDD */
  fc_estimator_t est;
  fc_control_t ctl;
  fc_target_t target;
  fc_counters_t counters;
  fc_tx_ring_t tx;
  fc_mav_rx_t mav_rx;

  fc_time_t now_us, boot_us, last_step_us;
  uint32_t now_wraps;  /* 2^32 us periods: now_us64 = wraps << 32 | now_us */
  uint32_t boot_ms;    /* time_boot_ms, counted without 64-bit division */
  uint16_t ms_frac_us;
  uint32_t step_count;
  uint8_t armed;
  uint8_t mode; /* fc_mode_t */
  uint8_t failsafe;
  uint8_t landed;
  uint8_t params_dirty;
  uint8_t tx_seq;
  int8_t lost_motor;
  float lost_motor_thrust; /* fraction of nominal still available */

  /* mode bookkeeping */
  fc_time_t mode_t_us;    /* when the current mode was entered */
  fc_time_t companion_hb_us;
  fc_time_t fs_hold_us; /* when the link-loss hold began */
  uint8_t companion_seen;
  float hold_pos[3];
  float hold_yaw;
  float takeoff_alt_m;   /* target altitude (NED z, negative up) */
  float home[3];
  uint16_t landed_steps;  /* steps in a row with touchdown evidence (fc_modes.c) */
  uint8_t contact_hold;   /* steps of ground contact left (FC_GROUND_CONTACT_HOLD_STEPS) */

  /* manual control (MANUAL_CONTROL), normalised -1..1 (throttle 0..1) */
  float stick[4];
  fc_time_t stick_t_us;

  /* attitude setpoint (from the position loop or the sticks) */
  fc_quat_t q_sp;
  float thrust_sp_n;    /* collective thrust */
  float yaw_rate_sp;
  uint8_t yaw_free;     /* motor-loss mode: do not control yaw */
  float torque_cmd[3];  /* last commanded body torques */
  float torque_out[3];  /* torques the mixer could deliver */
  float motor_thrust_n[FC_MOTORS];
  float motor_u[FC_MOTORS];
  uint8_t mixer_saturated;
  uint32_t sat_steps;

  /* telemetry scheduling: accumulated time per stream */
  float sched_s[6];
  float imu_sum[6];
  uint8_t imu_n;
  uint16_t param_send_index; /* PARAM_REQUEST_LIST progress; FC_PARAM_COUNT when idle */
  uint8_t esc_rpm_ok;
  float esc_rpm[FC_MOTORS];
  float battery_v, battery_a;
  float baro_pa;
  uint8_t sys_msg_phase;
  fc_params_t params; /* last: read through FC_PARAM, mostly once per use */
} fc_state_t;

/* STATUSTEXT messages, kept in flash (FC_ROM) as a table. */
#define FC_TEXT_TABLE(X) \
  X(ARMED, "Armed") \
  X(DISARMED, "Disarmed") \
  X(ARM_NO_ATT, "Arm refused: attitude not settled") \
  X(ARM_TILT, "Arm refused: vehicle tilted") \
  X(ARM_BATT, "Arm refused: battery low") \
  X(ARM_IMU, "Arm refused: IMU not healthy") \
  X(ARM_POS, "Arm refused: no position estimate") \
  X(ARM_MOTOR_LOSS, "Arm refused: motor-loss latched") \
  X(FS_COMPANION, "Failsafe: companion link lost, hold then land") \
  X(FS_VISION, "Failsafe: vision lost, altitude hold and land") \
  X(FS_BATTERY, "Failsafe: battery low, landing") \
  X(FS_IMU, "Failsafe: IMU lost") \
  X(MOTOR_LOSS, "EMERGENCY: motor loss, descending on 3 rotors") \
  X(LANDED, "Landed") \
  X(PARAM_RANGE, "Param refused: out of range") \
  X(VISION_RESET, "Vision reset: estimate re-anchored")

enum {
  FC_TEXT_NONE = 0,
#define FC_TEXT_ENUM(id, text) FC_TEXT_##id,
  FC_TEXT_TABLE(FC_TEXT_ENUM)
#undef FC_TEXT_ENUM
  FC_TEXT_COUNT
};

void fc_init(fc_state_t *st, const fc_params_t *params_or_null);
void fc_rx_byte(fc_state_t *st, uint8_t byte, fc_time_t t_us);
void fc_step(fc_state_t *st, const fc_inputs_t *in, fc_outputs_t *out);
/* Next byte for the UART; returns 0 when the ring is empty (byte untouched). */
int fc_tx_pop(fc_state_t *st, uint8_t *byte);
uint16_t fc_tx_pending(const fc_state_t *st);

/* Internal interfaces between the core modules. */
void fc_estimator_reset(fc_state_t *st);
void fc_estimator_step(fc_state_t *st, const fc_inputs_t *in, float dt);
/* att = {roll, pitch} of the vision estimate (NaN: not provided) */
void fc_estimator_vision(fc_state_t *st, fc_time_t stamp_us, const float pos[3],
                         const float att[2], float yaw, uint8_t reset_counter);
float fc_estimator_baro_alt_m(float pa);
/* A vision estimate arrived within VIS_TIMEOUT_S. */
uint8_t fc_vision_fresh(const fc_state_t *st);

void fc_control_reset(fc_state_t *st);
/* Position loop: setpoint -> attitude setpoint + collective (st->q_sp, st->thrust_sp_n). */
void fc_position_control(fc_state_t *st, float dt);
/* Attitude loop: st->q_sp -> st->torque_cmd, by the selected controller. */
void fc_attitude_control(fc_state_t *st, float dt);
/* Mixer: collective + torques -> motor thrusts and commands, with saturation priority. */
void fc_mix(fc_state_t *st);
/* Normalised rotor-speed command 0..1 -> ESC pulse 1000..2000 us. */
uint16_t fc_pwm_us(float u);
/* Update the delivered-torque observer from the mixer output (after fc_mix). */
void fc_control_observe(fc_state_t *st, float dt);

/* Pure attitude controllers (also reached by the host library for the controller study).
 * err: angle error [rad] (setpoint - estimate, body axes), rate: body rate [rad/s],
 * tau_est: delivered-torque estimate; returns the commanded torque for that axis. */
float fc_lqr_axis(const float k[3], float err, float rate_err, float tau_est);

void fc_modes_step(fc_state_t *st, const fc_inputs_t *in, float dt);
/* One step of touchdown evidence (fc_modes.c's land detector): counts it in landed_steps
 * and keeps contact_hold, the mixer's ground contact, with its hysteresis. */
void fc_touchdown_evidence(fc_state_t *st, uint8_t descending, uint8_t evidence);
void fc_set_mode(fc_state_t *st, fc_mode_t mode);
/* The mode flies on the position estimate (needs vision). */
uint8_t fc_mode_needs_position(uint8_t mode);
/* FC_TEXT_NONE when arming is allowed, otherwise the FC_TEXT_ARM_* reason. */
uint8_t fc_arm_check(const fc_state_t *st, fc_mode_t mode);
void fc_arm(fc_state_t *st, uint8_t arm);

void fc_mavlink_handle_byte(fc_state_t *st, uint8_t byte);
void fc_mavlink_telemetry(fc_state_t *st, const fc_inputs_t *in, float dt);
void fc_statustext(fc_state_t *st, uint8_t severity, uint8_t text_id);

#endif
