/*
 * Modes, arming and failsafes as explicit, testable state (ArduPilot style): each step the
 * failsafe conditions are evaluated, the mode may change, and the mode fills the position
 * target or the attitude setpoint for the controllers.
 */
#include <string.h>

#include "fc.h"

#define FC_G FC_AF_GRAVITY_M_S2
#define TARGET_TIMEOUT_US 500000u
#define POS_DECIMATION (FC_LOOP_HZ / 50) /* position loop at 50 Hz */
#define STICK_TIMEOUT_US 500000u
#define LANDED_STEPS (FC_LOOP_HZ / 2)       /* 0.5 s of "landed" evidence */
#define IDLE_DISARM_US 10000000u            /* armed on the ground, idle: disarm after 10 s */
#define MAV_SEVERITY_CRITICAL 2
#define MAV_SEVERITY_WARNING 4
#define MAV_SEVERITY_INFO 6

uint8_t fc_mode_needs_position(uint8_t m) {
  return m == FC_MODE_POSCTL || m == FC_MODE_OFFBOARD || m == FC_MODE_MISSION ||
         m == FC_MODE_HOLD || m == FC_MODE_TAKEOFF || m == FC_MODE_RTL;
}

static float yaw_now(const fc_state_t *st) { return fc_quat_yaw(&st->est.q); }

static void capture_hold(fc_state_t *st) {
  memcpy(st->hold_pos, st->est.pos, sizeof(st->hold_pos));
  st->hold_yaw = yaw_now(st);
}

void fc_set_mode(fc_state_t *st, fc_mode_t mode) {
  if (mode >= FC_MODE_COUNT) return;
  if (st->mode == FC_MODE_MOTOR_LOSS && mode != FC_MODE_MOTOR_LOSS && st->armed) return;
  if (mode != st->mode) {
    capture_hold(st);
    st->mode_t_us = st->now_us;
    if (mode == FC_MODE_TAKEOFF) {
      st->takeoff_alt_m = st->est.pos[2] - FC_PARAM(st, TKO_ALT_M);
    }
  }
  st->mode = (uint8_t)mode;
  st->yaw_free = (mode == FC_MODE_MOTOR_LOSS);
}

uint8_t fc_arm_check(const fc_state_t *st, fc_mode_t mode) {
  if (!st->est.att_ok) return FC_TEXT_ARM_NO_ATT;
  if (st->failsafe & FC_FS_IMU_LOST) return FC_TEXT_ARM_IMU;
  float r, p, y;
  fc_quat_to_euler(&st->est.q, &r, &p, &y);
  float tilt_max = FC_PARAM(st, ARM_TILT_DEG) * FC_DEG2RAD;
  if (fc_absf(r) > tilt_max || fc_absf(p) > tilt_max) return FC_TEXT_ARM_TILT;
  if (st->battery_v > 1.0f && st->battery_v < FC_PARAM(st, BAT_ARM_V)) return FC_TEXT_ARM_BATT;
  if (fc_mode_needs_position(mode) && !fc_vision_fresh(st)) return FC_TEXT_ARM_POS;
  if (st->lost_motor >= 0) return FC_TEXT_ARM_MOTOR_LOSS;
  return FC_TEXT_NONE;
}

void fc_arm(fc_state_t *st, uint8_t arm) {
  if (arm == st->armed) return;
  st->armed = arm;
  fc_control_reset(st);
  st->landed = 1;
  st->landed_steps = 0;
  st->contact_hold = 0;
  st->mode_t_us = st->now_us;
  if (arm) {
    capture_hold(st);
    memcpy(st->home, st->est.pos, sizeof(st->home));
    st->failsafe &= (uint8_t)~(FC_FS_COMPANION_LOST | FC_FS_VISION_LOST | FC_FS_BATTERY_LOW);
  } else if (st->mode == FC_MODE_MOTOR_LOSS || st->mode == FC_MODE_LAND ||
             st->mode == FC_MODE_RTL || st->mode == FC_MODE_TAKEOFF) {
    st->mode = FC_MODE_HOLD;
    st->yaw_free = 0;
  }
  fc_statustext(st, MAV_SEVERITY_INFO, arm ? FC_TEXT_ARMED : FC_TEXT_DISARMED);
}

static void set_target_pos(fc_state_t *st, const float pos[3], float yaw) {
  fc_target_t *t = &st->target;
  memcpy(t->pos, pos, sizeof(t->pos));
  memset(t->vel, 0, sizeof(t->vel));
  memset(t->acc, 0, sizeof(t->acc));
  t->yaw = yaw;
  t->use_pos_xy = t->use_pos_z = 1;
  t->use_vel = t->use_acc = 0;
  t->use_yaw = 1;
  t->use_yaw_rate = 0;
}

/* Hold the hold point and heading (a function of its own: each inline copy of the call
 * costs the AVR ~25 bytes of argument loads). */
static void hold_target(fc_state_t *st) { set_target_pos(st, st->hold_pos, st->hold_yaw); }

/* Descend at `speed` holding xy if there is a position estimate, level attitude if not. */
static void descend(fc_state_t *st, float speed) {
  fc_target_t *t = &st->target;
  hold_target(st);
  t->use_pos_z = 0;
  t->use_vel = 1;
  t->vel[2] = speed;
  if (!fc_vision_fresh(st)) {
    t->use_pos_xy = 0; /* velocity 0 on an estimate that drifts: close to "level" */
  }
}

/* Say why (STATUSTEXT CRITICAL) and go to the failsafe's mode. */
static void failsafe_to(fc_state_t *st, uint8_t text_id, fc_mode_t mode) {
  fc_statustext(st, MAV_SEVERITY_CRITICAL, text_id);
  fc_set_mode(st, mode);
}

static void failsafes(fc_state_t *st, const fc_inputs_t *in) {
  uint8_t prev = st->failsafe;
  uint8_t fs = st->failsafe & FC_FS_MOTOR_LOSS;
  if (st->companion_seen && FC_ELAPSED(st->now_us, st->companion_hb_us) > FC_SEC_US(FC_PARAM(st, FS_HB_TIMEOUT)))
    fs |= FC_FS_COMPANION_LOST;
  if (st->est.vision_seen && !fc_vision_fresh(st)) fs |= FC_FS_VISION_LOST;
  if (in->battery_ok && in->battery_v > 1.0f && in->battery_v < FC_PARAM(st, BAT_LOW_V))
    fs |= FC_FS_BATTERY_LOW;
  if (!in->imu_ok) fs |= FC_FS_IMU_LOST;
  st->failsafe = fs;
  uint8_t rising = (uint8_t)(fs & ~prev);
  if (!st->armed || st->landed) return;
  fc_mode_t m = (fc_mode_t)st->mode;
  if (m == FC_MODE_MOTOR_LOSS) return;
  if (rising & FC_FS_IMU_LOST) fc_statustext(st, MAV_SEVERITY_CRITICAL, FC_TEXT_FS_IMU);
  if ((rising & FC_FS_BATTERY_LOW) && m != FC_MODE_LAND)
    failsafe_to(st, FC_TEXT_FS_BATTERY, FC_MODE_LAND);
  if ((rising & FC_FS_VISION_LOST) && m != FC_MODE_LAND && m != FC_MODE_STABILIZED &&
      m != FC_MODE_ALTCTL)
    failsafe_to(st, FC_TEXT_FS_VISION, FC_MODE_LAND);
  if ((rising & FC_FS_COMPANION_LOST) && m != FC_MODE_LAND) {
    failsafe_to(st, FC_TEXT_FS_COMPANION, FC_MODE_HOLD);
    st->fs_hold_us = st->now_us;
  }
  /* companion still lost after the hold time: land */
  if ((fs & FC_FS_COMPANION_LOST) && st->mode == FC_MODE_HOLD &&
      FC_ELAPSED(st->now_us, st->fs_hold_us) > FC_SEC_US(FC_PARAM(st, FS_HOLD_S))) {
    fc_set_mode(st, FC_MODE_LAND);
  }
}

/* Touchdown: descending, and either the thrust asked for below 0.75 of hover while the
 * estimate says the vehicle no longer sinks, or the thrust asked for below half of hover
 * while something other than the rotors carries the vehicle. In the air the accelerometer
 * reads the rotors' thrust per kg, on the ground the floor's push too (about 1 g, read
 * upwards in NED: fc_estimator.c): PX4's land detector's ground-contact test, independent of
 * the position estimate. Evidence held FC_GROUND_CONTACT_STEPS is ground contact, and the
 * mixer then stops raising the collective for attitude (fc_mixer.c) until
 * FC_GROUND_CONTACT_HOLD_STEPS after the evidence stops (a three-rotor touchdown against a
 * backpack in veg demo --fault motor=3,at=26 lost it for 2-5 steps a bounce, the collective
 * rose each time, and the vehicle hopped on the floor for 2.7 s). Disarming still takes
 * LANDED_STEPS of evidence in a row. Half of hover
 * keeps it from firing in the air on a wrong thrust model: reading 0.9 g there would need
 * the rotors to give 1.8 times the thrust asked for (a mass parameter 40 % high gives 1.4,
 * and at 0.75 of hover this test disarmed such a vehicle in the air: tests/firmware/
 * test_fw_flight.py). A VIO estimate that drifted up after touchdown (veg demo --nav vio --fault
 * motor=3,at=26: 0.6 m while the vehicle slid on the floor) kept the velocity test from
 * ever holding. */
void fc_touchdown_evidence(fc_state_t *st, uint8_t descending, uint8_t evidence) {
  st->landed_steps = evidence ? (uint16_t)(st->landed_steps + 1) : 0;
  if (!descending) {
    st->contact_hold = 0;
  } else if (st->landed_steps >= FC_GROUND_CONTACT_STEPS) {
    st->contact_hold = FC_GROUND_CONTACT_HOLD_STEPS;
  } else if (st->contact_hold) {
    st->contact_hold--;
  }
}

static void landed_detector(fc_state_t *st) {
  float hover = FC_PARAM(st, MASS_KG) * FC_G;
  uint8_t descending = st->mode == FC_MODE_LAND || st->mode == FC_MODE_MOTOR_LOSS;
  uint8_t settled = st->thrust_sp_n < 0.75f * hover && fc_absf(st->est.vel[2]) < 0.25f;
  uint8_t carried = st->thrust_sp_n < 0.5f * hover && st->est.lift_lp_m_s2 > 0.9f * FC_G;
  uint8_t evidence = descending && (settled || carried) &&
                     FC_ELAPSED(st->now_us, st->mode_t_us) > 1000000u;
  fc_touchdown_evidence(st, descending, evidence);
  if (st->landed_steps > LANDED_STEPS) {
    st->landed = 1;
    fc_statustext(st, MAV_SEVERITY_INFO, FC_TEXT_LANDED);
    fc_arm(st, 0);
  }
}

/* The yaw stick turns the held heading at up to 1.5 rad/s. */
static void stick_yaw(fc_state_t *st) {
  st->hold_yaw = fc_wrap_pi(st->hold_yaw + st->stick[3] * (1.5f / FC_LOOP_HZ));
}

/* Throttle stick -> climb rate [m/s, NED: negative up]: centre holds, full up Z_VEL_MAX. */
static float stick_climb(const fc_state_t *st) {
  return (0.5f - st->stick[2]) * 2.0f * FC_PARAM(st, Z_VEL_MAX);
}

static void stick_attitude(fc_state_t *st, uint8_t fresh) {
  float tilt = FC_PARAM(st, TILT_MAX_DEG) * FC_DEG2RAD;
  float roll = fresh ? st->stick[1] * tilt : 0.0f;
  float pitch = fresh ? -st->stick[0] * tilt : 0.0f; /* stick forward = nose down */
  if (fresh) stick_yaw(st);
  fc_quat_from_euler(roll, pitch, st->hold_yaw, &st->q_sp);
  st->yaw_rate_sp = 0.0f;
}

/* Fills st->target (position modes) or st->q_sp + thrust (manual modes).
 * Returns 1 when the position loop should run. */
static uint8_t mode_setpoints(fc_state_t *st) {
  fc_target_t *t = &st->target;
  float hover = FC_PARAM(st, MASS_KG) * FC_G;
  uint8_t fresh_stick = FC_ELAPSED(st->now_us, st->stick_t_us) < STICK_TIMEOUT_US;
  switch ((fc_mode_t)st->mode) {
    case FC_MODE_STABILIZED:
      stick_attitude(st, fresh_stick);
      st->thrust_sp_n = (fresh_stick ? st->stick[2] : 0.5f) * 2.0f * hover;
      return 0;
    case FC_MODE_ALTCTL:
      if (fresh_stick) st->hold_pos[2] += stick_climb(st) * (1.0f / FC_LOOP_HZ);
      hold_target(st);
      t->use_pos_xy = 0;
      t->use_vel = 1;
      return 1;
    case FC_MODE_POSCTL: {
      float v = FC_PARAM(st, POS_VEL_MAX);
      if (fresh_stick) {
        float c = cosf(st->hold_yaw), s = sinf(st->hold_yaw);
        float fwd = st->stick[0] * v, right = st->stick[1] * v;
        st->hold_pos[0] += (c * fwd - s * right) / FC_LOOP_HZ;
        st->hold_pos[1] += (s * fwd + c * right) / FC_LOOP_HZ;
        st->hold_pos[2] += stick_climb(st) * (1.0f / FC_LOOP_HZ);
        stick_yaw(st);
      }
      hold_target(st);
      return 1;
    }
    case FC_MODE_OFFBOARD:
    case FC_MODE_MISSION:
      if (FC_ELAPSED(st->now_us, t->t_us) > TARGET_TIMEOUT_US) {
        /* no fresh target: hold where we are (PX4 falls back to hold too) */
        fc_set_mode(st, FC_MODE_HOLD);
        hold_target(st);
      }
      return 1;
    case FC_MODE_HOLD:
      hold_target(st);
      return 1;
    case FC_MODE_TAKEOFF: {
      /* climb from the altitude the mode was entered at (hold_pos z) at TKO_SPEED */
      float speed = FC_PARAM(st, TKO_SPEED);
      float z = st->hold_pos[2] - speed * (float)(st->now_us - st->mode_t_us) * 1e-6f;
      uint8_t ramping = z > st->takeoff_alt_m;
      hold_target(st);
      t->pos[2] = ramping ? z : st->takeoff_alt_m;
      t->use_vel = 1;
      t->vel[2] = ramping ? -speed : 0.0f;
      if (!ramping && fc_absf(st->est.pos[2] - st->takeoff_alt_m) < 0.1f) {
        /* hold the takeoff point, not wherever the climb drifted to: the mode change
         * captures the current position and heading, the target (that point) replaces it */
        fc_set_mode(st, FC_MODE_HOLD);
        memcpy(st->hold_pos, t->pos, sizeof(st->hold_pos));
        st->hold_yaw = t->yaw;
      }
      return 1;
    }
    case FC_MODE_LAND:
      descend(st, FC_PARAM(st, LAND_SPEED));
      return 1;
    case FC_MODE_MOTOR_LOSS:
      /* A fresh companion target steers the three-rotor flight to a landing zone (issue 8:
       * the companion plans the route and the descent profile); without one the FC
       * descends at ML_DESC_SPD over the last target or the point the fault happened. */
      if (t->use_pos_xy && FC_ELAPSED(st->now_us, t->t_us) <= TARGET_TIMEOUT_US) {
        memcpy(st->hold_pos, t->pos, 2 * sizeof(float));
        return 1;
      }
      descend(st, FC_PARAM(st, ML_DESC_SPD));
      return 1;
    case FC_MODE_RTL: {
      hold_target(st);
      memcpy(t->pos, st->home, 2 * sizeof(float)); /* home's north and east, held altitude */
      float dx = st->est.pos[0] - st->home[0], dy = st->est.pos[1] - st->home[1];
      if (dx * dx + dy * dy < 0.09f) fc_set_mode(st, FC_MODE_LAND);
      return 1;
    }
    default:
      return 0;
  }
}

void fc_modes_step(fc_state_t *st, const fc_inputs_t *in, float dt) {
  failsafes(st, in);
  if (!st->armed) {
    st->thrust_sp_n = 0.0f;
    return;
  }
  uint8_t pos_loop = mode_setpoints(st);
  /* On the ground: stay idle until the mode asks to climb (takeoff, a target above, throttle). */
  if (st->landed) {
    uint8_t climb = 0;
    if (st->mode == FC_MODE_TAKEOFF) climb = 1;
    if ((st->mode == FC_MODE_OFFBOARD || st->mode == FC_MODE_MISSION) && st->target.use_pos_z &&
        st->target.pos[2] < st->est.pos[2] - 0.3f)
      climb = 1;
    if ((st->mode == FC_MODE_STABILIZED || st->mode == FC_MODE_ALTCTL ||
         st->mode == FC_MODE_POSCTL) && st->stick[2] > 0.65f)
      climb = 1;
    if (!climb) {
      fc_control_reset(st);
      capture_hold(st);
      st->q_sp = st->est.q;
      st->thrust_sp_n = 0.0f;
      memset(st->torque_cmd, 0, sizeof(st->torque_cmd));
      if (FC_ELAPSED(st->now_us, st->mode_t_us) > IDLE_DISARM_US && st->mode_t_us != 0) fc_arm(st, 0);
      return;
    }
    st->landed = 0;
  }
  /* the position loop runs at 50 Hz (PX4's rate for it); the attitude loop every step */
  if (pos_loop && st->ctl.pos_div == 0) fc_position_control(st, dt * POS_DECIMATION);
  if (++st->ctl.pos_div >= POS_DECIMATION) st->ctl.pos_div = 0;
  fc_attitude_control(st, dt);
  landed_detector(st);
}
