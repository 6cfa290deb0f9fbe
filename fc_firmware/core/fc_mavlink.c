/*
 * MAVLink 2 for the flight controller: parse received bytes (generated C library, fed one
 * byte at a time with explicit buffers: no hidden channel globals), handle the messages the
 * FC accepts, stream telemetry at the rates in the parameter table.
 *
 * Mode encoding: PX4's custom_mode (main mode << 16 | sub mode << 24) with autopilot
 * MAV_AUTOPILOT_PX4, so QGroundControl shows the modes and MAVSDK's Action plugin can set
 * them (README, "Flight modes").
 */
#include <stddef.h>
#include <string.h>

#include "fc.h"

#define SEV_CRITICAL 2
#define SEV_WARNING 4
#define SEV_INFO 6
#define FORCE_MAGIC 21196.0f /* MAVLink's "force arm/disarm" value of param2 */
#define TEXT_MAX 50

/* ---- what the parser accepts: only the messages the FC handles ---- */
#define RX_ENTRY(NAME, flags, ts, tc) \
  {MAVLINK_MSG_ID_##NAME, MAVLINK_MSG_ID_##NAME##_CRC, MAVLINK_MSG_ID_##NAME##_MIN_LEN, \
   MAVLINK_MSG_ID_##NAME##_LEN, flags, ts, tc}
static const mavlink_msg_entry_t RX_ENTRIES[] FC_ROM = {
    RX_ENTRY(HEARTBEAT, 0, 0, 0),
    RX_ENTRY(SET_MODE, 1, 4, 0),
    RX_ENTRY(PARAM_REQUEST_READ, 3, 2, 3),
    RX_ENTRY(PARAM_REQUEST_LIST, 3, 0, 1),
    RX_ENTRY(PARAM_SET, 3, 4, 5),
    RX_ENTRY(MANUAL_CONTROL, 1, 10, 0),
    RX_ENTRY(COMMAND_INT, 3, 30, 31),
    RX_ENTRY(COMMAND_LONG, 3, 30, 31),
    RX_ENTRY(SET_POSITION_TARGET_LOCAL_NED, 3, 50, 51),
    RX_ENTRY(VISION_POSITION_ESTIMATE, 0, 0, 0),
    RX_ENTRY(TIMESYNC, 0, 0, 0),
};

const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid) {
#ifdef FC_ROM_PTR
  /* the table is in flash: copy the match out (constant data, not flight state) */
  static mavlink_msg_entry_t found;
  for (uint8_t i = 0; i < sizeof(RX_ENTRIES) / sizeof(RX_ENTRIES[0]); i++) {
    memcpy_P(&found, &RX_ENTRIES[i], sizeof(found));
    if (found.msgid == msgid) return &found;
  }
#else
  for (uint8_t i = 0; i < sizeof(RX_ENTRIES) / sizeof(RX_ENTRIES[0]); i++) {
    if (RX_ENTRIES[i].msgid == msgid) return &RX_ENTRIES[i];
  }
#endif
  return 0;
}

/* ---- STATUSTEXT strings in flash ---- */
#define FC_TEXT_STR(id, text) static const char fc_text_##id[] FC_ROM = text;
FC_TEXT_TABLE(FC_TEXT_STR)
#undef FC_TEXT_STR
static const char *const fc_texts[FC_TEXT_COUNT] FC_ROM = {
    0,
#define FC_TEXT_PTR(id, text) fc_text_##id,
    FC_TEXT_TABLE(FC_TEXT_PTR)
#undef FC_TEXT_PTR
};

/* ---- transmit: finalize into a stack message, copy the frame into the TX ring ---- */
/* Index arithmetic by compare, not modulo: the ring size need not be a power of two, and a
 * 16-bit modulo per byte would cost the AVR ~200 cycles. */
static uint16_t ring_free(const fc_tx_ring_t *r) {
  fc_ring_idx_t head = r->head, tail = r->tail;
  uint16_t used = head >= tail ? (uint16_t)(head - tail) : (uint16_t)(FC_TX_RING_SIZE - tail + head);
  return (uint16_t)(FC_TX_RING_SIZE - 1u - used);
}

static void ring_put(fc_tx_ring_t *r, uint8_t b) {
  fc_ring_idx_t h = r->head;
  r->buf[h] = b;
  r->head = (fc_ring_idx_t)(h + 1u == FC_TX_RING_SIZE ? 0u : h + 1u);
}

uint16_t fc_tx_pending(const fc_state_t *st) {
  return (uint16_t)(FC_TX_RING_SIZE - 1u - ring_free(&st->tx));
}

int fc_tx_pop(fc_state_t *st, uint8_t *byte) {
  fc_tx_ring_t *r = &st->tx;
  if (r->head == r->tail) return 0;
  fc_ring_idx_t t = r->tail;
  *byte = r->buf[t];
  r->tail = (fc_ring_idx_t)(t + 1u == FC_TX_RING_SIZE ? 0u : t + 1u);
  return 1;
}

static uint8_t sysid(const fc_state_t *st) { return (uint8_t)FC_PARAM(st, SYSID_THISMAV); }

static uint64_t now_us64(const fc_state_t *st) {
  return ((uint64_t)st->now_wraps << 32) | st->now_us;
}

/* Frame a payload struct straight into the TX ring. With MAVLink's aligned fields on a
 * little-endian CPU the generated mavlink_<msg>_t struct is the wire layout (the generated
 * pack functions memcpy it too), so no mavlink_message_t is needed to send: header, payload
 * with MAVLink 2's trailing zeros trimmed, X.25 CRC over header + payload + CRC_EXTRA. */
static void send_payload(fc_state_t *st, uint32_t msgid, uint8_t crc_extra, const void *payload,
                         uint8_t len) {
  const uint8_t *p = (const uint8_t *)payload;
  while (len > 1 && p[len - 1] == 0) len--;
  if (ring_free(&st->tx) < (uint16_t)(MAVLINK_NUM_NON_PAYLOAD_BYTES + len)) {
    st->counters.tx_overflow++;
    return;
  }
  uint8_t hdr[MAVLINK_CORE_HEADER_LEN] = {len, 0, 0, st->tx_seq++, sysid(st), FC_COMP_ID,
                                          (uint8_t)msgid, (uint8_t)(msgid >> 8),
                                          (uint8_t)(msgid >> 16)};
  uint16_t crc = X25_INIT_CRC;
  ring_put(&st->tx, MAVLINK_STX);
  for (uint8_t i = 0; i < sizeof(hdr); i++) {
    ring_put(&st->tx, hdr[i]);
    crc_accumulate(hdr[i], &crc);
  }
  for (uint8_t i = 0; i < len; i++) {
    ring_put(&st->tx, p[i]);
    crc_accumulate(p[i], &crc);
  }
  crc_accumulate(crc_extra, &crc);
  ring_put(&st->tx, (uint8_t)(crc & 0xFF));
  ring_put(&st->tx, (uint8_t)(crc >> 8));
}

#define SEND(st, NAME, ptr)                                                     \
  send_payload(st, MAVLINK_MSG_ID_##NAME, MAVLINK_MSG_ID_##NAME##_CRC, ptr, \
               MAVLINK_MSG_ID_##NAME##_LEN)

void fc_statustext(fc_state_t *st, uint8_t severity, uint8_t text_id) {
  if (text_id == FC_TEXT_NONE || text_id >= FC_TEXT_COUNT) return;
  char text[TEXT_MAX];
#ifdef FC_ROM_PTR
  const char *src = (const char *)FC_ROM_PTR(&fc_texts[text_id]);
#else
  const char *src = fc_texts[text_id];
#endif
  uint8_t i = 0;
  for (; i < TEXT_MAX; i++) {
    text[i] = (char)FC_ROM_BYTE(&src[i]);
    if (text[i] == '\0') break;
  }
  mavlink_statustext_t m;
  memset(&m, 0, sizeof(m));
  m.severity = severity;
  memcpy(m.text, text, i < TEXT_MAX ? i : TEXT_MAX);
  SEND(st, STATUSTEXT, &m);
}

/* ---- modes on the wire (PX4 encoding) ---- */
enum { PX4_MANUAL = 1, PX4_ALTCTL = 2, PX4_POSCTL = 3, PX4_AUTO = 4, PX4_OFFBOARD = 6,
       PX4_STABILIZED = 7 };
enum { PX4_AUTO_READY = 1, PX4_AUTO_TAKEOFF = 2, PX4_AUTO_LOITER = 3, PX4_AUTO_MISSION = 4,
       PX4_AUTO_RTL = 5, PX4_AUTO_LAND = 6 };

static uint32_t custom_mode(const fc_state_t *st) {
  static const uint8_t MAIN[FC_MODE_COUNT] = {PX4_STABILIZED, PX4_ALTCTL, PX4_POSCTL,
                                              PX4_OFFBOARD,   PX4_AUTO,   PX4_AUTO,
                                              PX4_AUTO,       PX4_AUTO,   PX4_AUTO,
                                              PX4_AUTO};
  static const uint8_t SUB[FC_MODE_COUNT] = {0, 0, 0, 0, PX4_AUTO_MISSION, PX4_AUTO_LOITER,
                                             PX4_AUTO_TAKEOFF, PX4_AUTO_LAND, PX4_AUTO_RTL,
                                             PX4_AUTO_LAND};
  return ((uint32_t)MAIN[st->mode] << 16) | ((uint32_t)SUB[st->mode] << 24);
}

/* -1 when the PX4 mode has no Veg equivalent */
static int mode_from_px4(uint8_t main_mode, uint8_t sub_mode) {
  switch (main_mode) {
    case PX4_MANUAL:
    case PX4_STABILIZED: return FC_MODE_STABILIZED;
    case PX4_ALTCTL: return FC_MODE_ALTCTL;
    case PX4_POSCTL: return FC_MODE_POSCTL;
    case PX4_OFFBOARD: return FC_MODE_OFFBOARD;
    case PX4_AUTO:
      switch (sub_mode) {
        case 0:
        case PX4_AUTO_READY:
        case PX4_AUTO_LOITER: return FC_MODE_HOLD;
        case PX4_AUTO_TAKEOFF: return FC_MODE_TAKEOFF;
        case PX4_AUTO_MISSION: return FC_MODE_MISSION;
        case PX4_AUTO_RTL: return FC_MODE_RTL;
        case PX4_AUTO_LAND: return FC_MODE_LAND;
        default: return -1;
      }
    default: return -1;
  }
}

static uint8_t request_mode(fc_state_t *st, int mode) {
  if (mode < 0) return MAV_RESULT_UNSUPPORTED;
  if (st->mode == FC_MODE_MOTOR_LOSS && st->armed && mode != FC_MODE_MOTOR_LOSS)
    return MAV_RESULT_DENIED;
  if (st->armed && fc_mode_needs_position((uint8_t)mode) && !fc_vision_fresh(st))
    return MAV_RESULT_DENIED;
  if ((mode == FC_MODE_OFFBOARD || mode == FC_MODE_MISSION) && st->armed &&
      FC_ELAPSED(st->now_us, st->target.t_us) > 500000u)
    return MAV_RESULT_DENIED; /* PX4: offboard needs a live setpoint stream first */
  if ((mode == FC_MODE_TAKEOFF || mode == FC_MODE_LAND || mode == FC_MODE_RTL) && !st->armed)
    return MAV_RESULT_DENIED;
  fc_set_mode(st, (fc_mode_t)mode);
  return MAV_RESULT_ACCEPTED;
}

/* ---- parameters ---- */
static void send_param(fc_state_t *st, int index) {
  char name[17];
  fc_params_name(index, name);
  mavlink_param_value_t m;
  m.param_value = st->params.value[index];
  m.param_count = FC_PARAM_COUNT;
  m.param_index = (uint16_t)index;
  memcpy(m.param_id, name, 16);
  m.param_type = fc_params_type(index) == FC_PT_INT ? MAV_PARAM_TYPE_INT32 : MAV_PARAM_TYPE_REAL32;
  SEND(st, PARAM_VALUE, &m);
}

static void handle_param_set(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_param_set_t p;
  mavlink_msg_param_set_decode(msg, &p);
  if (p.target_system != sysid(st) || (p.target_component != FC_COMP_ID && p.target_component))
    return;
  char name[17];
  memcpy(name, p.param_id, 16);
  name[16] = '\0';
  int index = fc_params_find(name);
  if (index < 0) {
    st->counters.rx_unhandled++;
    return;
  }
  float before = st->params.value[index];
  if (fc_params_set(&st->params, index, p.param_value) != 0) {
    st->counters.cmd_refused++;
    fc_statustext(st, SEV_WARNING, FC_TEXT_PARAM_RANGE);
  } else if (st->params.value[index] != before) {
    st->params_dirty = 1;
  }
  send_param(st, index); /* the current value, changed or not, is the answer */
}

static void handle_param_read(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_param_request_read_t p;
  mavlink_msg_param_request_read_decode(msg, &p);
  if (p.target_system != sysid(st) || (p.target_component != FC_COMP_ID && p.target_component))
    return;
  int index = p.param_index;
  if (index < 0) {
    char name[17];
    memcpy(name, p.param_id, 16);
    name[16] = '\0';
    index = fc_params_find(name);
  }
  if (index < 0 || index >= FC_PARAM_COUNT) {
    st->counters.rx_unhandled++;
    return;
  }
  send_param(st, index);
}

#define FINITE_MAX 3.0e38f /* a limit only inf exceeds: all_finite_within as "finite" */

/* All of v[0..n) finite and within +-lim (NaN and inf fail). */
static uint8_t all_finite_within(const float *v, uint8_t n, float lim) {
  for (uint8_t i = 0; i < n; i++)
    if (!fc_finitef(v[i]) || fc_absf(v[i]) > lim) return 0;
  return 1;
}

/* Copy the consecutive float fields FIRST..LAST of a decoded payload struct to the start of
 * the float array DST (checked at compile time: they must fit). One memcpy instead of a copy
 * per field, which costs the AVR ~16 bytes of code per float. */
#define PAYLOAD_SPAN(type, first, last) (offsetof(type, last) + sizeof(float) - offsetof(type, first))
#define PAYLOAD_FLOATS(dst, src, type, first, last)                                      \
  do {                                                                                  \
    (void)sizeof(char[PAYLOAD_SPAN(type, first, last) <= sizeof(dst) ? 1 : -1]);        \
    memcpy((dst), (const uint8_t *)(src) + offsetof(type, first),                       \
           PAYLOAD_SPAN(type, first, last));                                            \
  } while (0)

/* ---- commands ---- */
static uint8_t stream_param_for(float msg_id) {
  switch ((int)msg_id) {
    case MAVLINK_MSG_ID_HIGHRES_IMU: return FC_P_SR_IMU_HZ;
    case MAVLINK_MSG_ID_ATTITUDE:
    case MAVLINK_MSG_ID_ATTITUDE_QUATERNION: return FC_P_SR_ATT_HZ;
    case MAVLINK_MSG_ID_LOCAL_POSITION_NED: return FC_P_SR_POS_HZ;
    case MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
    case MAVLINK_MSG_ID_ESC_STATUS: return FC_P_SR_MOT_HZ;
    case MAVLINK_MSG_ID_SYS_STATUS:
    case MAVLINK_MSG_ID_BATTERY_STATUS:
    case MAVLINK_MSG_ID_EXTENDED_SYS_STATE: return FC_P_SR_SYS_HZ;
    default: return 0xFF;
  }
}

static void send_autopilot_version(fc_state_t *st) {
  mavlink_autopilot_version_t m;
  memset(&m, 0, sizeof(m));
  m.capabilities = MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST |
                   MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED |
                   MAV_PROTOCOL_CAPABILITY_COMMAND_INT | MAV_PROTOCOL_CAPABILITY_MISSION_INT;
  m.flight_sw_version = 0x00010000u; /* 0.1.0 */
  m.product_id = 0x5645u;            /* "VE" */
  SEND(st, AUTOPILOT_VERSION, &m);
}

static uint8_t do_command(fc_state_t *st, uint16_t cmd, const float p[7]) {
  /* NaN in a parameter a command does not use means "default" (MAVLink spec; MAVSDK sends
   * it); a NaN where the command needs a value is refused. */
  switch (cmd) {
    case MAV_CMD_COMPONENT_ARM_DISARM: {
      if (!fc_finitef(p[0])) return MAV_RESULT_DENIED;
      uint8_t force = p[1] == FORCE_MAGIC;
      if (p[0] > 0.5f) {
        if (st->armed) return MAV_RESULT_ACCEPTED;
        uint8_t why = fc_arm_check(st, (fc_mode_t)st->mode);
        if (why != FC_TEXT_NONE && !force) {
          fc_statustext(st, SEV_CRITICAL, why);
          return MAV_RESULT_DENIED;
        }
        fc_arm(st, 1);
        return MAV_RESULT_ACCEPTED;
      }
      if (!st->armed) return MAV_RESULT_ACCEPTED;
      if (!st->landed && !force) return MAV_RESULT_DENIED; /* in flight: land first */
      fc_arm(st, 0);
      return MAV_RESULT_ACCEPTED;
    }
    case MAV_CMD_NAV_TAKEOFF: {
      if (!st->armed) return MAV_RESULT_DENIED;
      if (!st->landed && st->mode != FC_MODE_HOLD) return MAV_RESULT_TEMPORARILY_REJECTED;
      uint8_t r = request_mode(st, FC_MODE_TAKEOFF);
      /* param 7: altitude above the takeoff point [m] (no GPS: home AMSL is 0) */
      if (r == MAV_RESULT_ACCEPTED && fc_finitef(p[6]) && p[6] > 0.2f && p[6] < 50.0f)
        st->takeoff_alt_m = st->est.pos[2] - p[6];
      return r;
    }
    case MAV_CMD_NAV_LAND: return request_mode(st, FC_MODE_LAND);
    case MAV_CMD_NAV_RETURN_TO_LAUNCH: return request_mode(st, FC_MODE_RTL);
    case MAV_CMD_DO_SET_MODE:
      if (!all_finite_within(p, 3, FINITE_MAX)) return MAV_RESULT_DENIED;
      if (!((uint8_t)p[0] & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)) return MAV_RESULT_UNSUPPORTED;
      return request_mode(st, mode_from_px4((uint8_t)p[1], (uint8_t)p[2]));
    case VEG_CMD_DO_MOTOR_LOSS: {
      if (!(p[0] >= 0.0f && p[0] <= 3.0f && p[1] >= 0.0f && p[1] <= 100.0f))
        return MAV_RESULT_DENIED; /* also refuses NaN */
      if (!st->armed || st->landed) return MAV_RESULT_DENIED;
      st->lost_motor = (int8_t)p[0];
      st->lost_motor_thrust = p[1] / 100.0f;
      st->failsafe |= FC_FS_MOTOR_LOSS;
      /* the mission's last target must not steer the three-rotor flight: only targets
       * sent after this command do (fc_modes.c, FC_MODE_MOTOR_LOSS) */
      st->target.t_us = st->now_us - 0x40000000u;
      fc_set_mode(st, FC_MODE_MOTOR_LOSS);
      fc_statustext(st, SEV_CRITICAL, FC_TEXT_MOTOR_LOSS);
      return MAV_RESULT_ACCEPTED;
    }
    case MAV_CMD_SET_MESSAGE_INTERVAL: {
      if (!all_finite_within(p, 2, FINITE_MAX)) return MAV_RESULT_DENIED;
      uint8_t idx = stream_param_for(p[0]);
      if (idx == 0xFF) return MAV_RESULT_UNSUPPORTED;
      float hz = p[1] < 0.0f ? 0.0f : (p[1] == 0.0f ? -1.0f : 1e6f / p[1]);
      if (hz < 0.0f) hz = fc_params_default(idx); /* 0: back to the default rate */
      return fc_params_set(&st->params, idx, hz) == 0 ? MAV_RESULT_ACCEPTED : MAV_RESULT_DENIED;
    }
    case MAV_CMD_REQUEST_MESSAGE:
      if (!fc_finitef(p[0])) return MAV_RESULT_DENIED;
      if ((int)p[0] == MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
        send_autopilot_version(st);
        return MAV_RESULT_ACCEPTED;
      }
      return stream_param_for(p[0]) != 0xFF ? MAV_RESULT_ACCEPTED : MAV_RESULT_UNSUPPORTED;
    case MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
      send_autopilot_version(st);
      return MAV_RESULT_ACCEPTED;
    case MAV_CMD_PREFLIGHT_STORAGE:
      if (st->armed || !fc_finitef(p[0])) return MAV_RESULT_DENIED;
      if ((int)p[0] == 1) {
        st->params_dirty = 1;
      } else if ((int)p[0] == 2) {
        fc_params_defaults(&st->params);
        st->params_dirty = 1;
      }
      return MAV_RESULT_ACCEPTED;
    default: return MAV_RESULT_UNSUPPORTED;
  }
}

static void ack(fc_state_t *st, uint16_t cmd, uint8_t result, const mavlink_message_t *from) {
  if (result != MAV_RESULT_ACCEPTED) st->counters.cmd_refused++;
  mavlink_command_ack_t m;
  memset(&m, 0, sizeof(m));
  m.command = cmd;
  m.result = result;
  m.target_system = from->sysid;
  m.target_component = from->compid;
  SEND(st, COMMAND_ACK, &m);
}

static uint8_t for_us(const fc_state_t *st, uint8_t target_system, uint8_t target_component) {
  return (target_system == sysid(st) || target_system == 0) &&
         (target_component == FC_COMP_ID || target_component == 0);
}

static void handle_command_long(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_command_long_t c;
  mavlink_msg_command_long_decode(msg, &c);
  if (!for_us(st, c.target_system, c.target_component)) return;
  float p[7];
  PAYLOAD_FLOATS(p, &c, mavlink_command_long_t, param1, param7);
  ack(st, c.command, do_command(st, c.command, p), msg);
}

static void handle_command_int(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_command_int_t c;
  mavlink_msg_command_int_decode(msg, &c);
  if (!for_us(st, c.target_system, c.target_component)) return;
  float p[7];
  PAYLOAD_FLOATS(p, &c, mavlink_command_int_t, param1, param4); /* p[0..3]: the header */
  p[4] = (float)c.x;
  p[5] = (float)c.y;
  p[6] = c.z;
  ack(st, c.command, do_command(st, c.command, p), msg);
}

/* ---- setpoints, vision, sticks, time ---- */
#define POS_LIMIT_M 500.0f
#define VEL_LIMIT_M_S 10.0f
#define ACC_LIMIT_M_S2 15.0f

static void handle_position_target(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_set_position_target_local_ned_t t;
  mavlink_msg_set_position_target_local_ned_decode(msg, &t);
  if (!for_us(st, t.target_system, t.target_component)) return;
  uint16_t m = t.type_mask;
  uint8_t use_pos = (m & 0x7u) == 0, use_vel = (m & 0x38u) == 0, use_acc = (m & 0x1C0u) == 0;
  uint8_t use_yaw = (m & 0x400u) == 0, use_yaw_rate = (m & 0x800u) == 0;
  /* x..z, vx..vz, afx..afz are nine consecutive floats of the payload: one copy (field by
   * field, the AVR spends ~16 bytes of code per float) */
  float pva[9];
  PAYLOAD_FLOATS(pva, &t, mavlink_set_position_target_local_ned_t, x, afz);
  float *pos = pva;
  const float *vel = pva + 3, *acc = pva + 6;
  uint8_t ok = (t.coordinate_frame == MAV_FRAME_LOCAL_NED ||
                t.coordinate_frame == MAV_FRAME_LOCAL_OFFSET_NED) &&
               (use_pos || use_vel) && !(m & 0x200u) /* force setpoints: unsupported */ &&
               (!use_pos || all_finite_within(pos, 3, POS_LIMIT_M)) &&
               (!use_vel || all_finite_within(vel, 3, VEL_LIMIT_M_S)) &&
               (!use_acc || all_finite_within(acc, 3, ACC_LIMIT_M_S2)) &&
               (!use_yaw || all_finite_within(&t.yaw, 1, 10.0f)) &&
               (!use_yaw_rate || all_finite_within(&t.yaw_rate, 1, 10.0f));
  if (!ok) { /* a bad target is ignored, never half-applied */
    st->counters.bad_targets++;
    return;
  }
  fc_target_t *tg = &st->target;
  if (t.coordinate_frame == MAV_FRAME_LOCAL_OFFSET_NED && use_pos)
    for (int i = 0; i < 3; i++) pos[i] += st->est.pos[i];
  if (use_pos) memcpy(tg->pos, pos, sizeof(tg->pos));
  memcpy(tg->vel, use_vel ? vel : (const float[3]){0, 0, 0}, sizeof(tg->vel));
  memcpy(tg->acc, use_acc ? acc : (const float[3]){0, 0, 0}, sizeof(tg->acc));
  tg->use_pos_xy = tg->use_pos_z = use_pos;
  tg->use_vel = use_vel;
  tg->use_acc = use_acc;
  tg->use_yaw = use_yaw;
  tg->yaw = use_yaw ? t.yaw : st->hold_yaw;
  tg->use_yaw_rate = use_yaw_rate;
  tg->yaw_rate = use_yaw_rate ? t.yaw_rate : 0.0f;
  if (!use_pos) { /* velocity-only: integrate a position so that stopping holds in place */
    memcpy(tg->pos, st->est.pos, sizeof(tg->pos));
  }
  tg->t_us = st->now_us;
}

static void handle_vision(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_vision_position_estimate_t v;
  mavlink_msg_vision_position_estimate_decode(msg, &v);
  float pos_att[5]; /* x, y, z, roll, pitch */
  PAYLOAD_FLOATS(pos_att, &v, mavlink_vision_position_estimate_t, x, pitch);
  const float *pos = pos_att;
  /* stale, future or uncertain estimates are refused rather than used as fresh */
  /* the companion stamps in FC time (TIMESYNC): its low 32 bits are our clock */
  fc_time_t stamp = v.usec ? (fc_time_t)v.usec : st->now_us;
  uint8_t ok = all_finite_within(pos, 3, 1e4f) && FC_TDIFF(stamp, st->now_us) <= 100000 &&
               FC_TDIFF(st->now_us, stamp) <= 500000 &&
               !(fc_finitef(v.covariance[0]) && v.covariance[0] > 0.25f);
  if (!ok) {
    st->counters.bad_vision++;
    return;
  }
  fc_estimator_vision(st, stamp, pos, pos_att + 3, v.yaw, v.reset_counter);
}

static void handle_manual(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_manual_control_t mc;
  mavlink_msg_manual_control_decode(msg, &mc);
  if (mc.target != sysid(st)) return;
  int16_t axes[4]; /* x, y, z, r: four consecutive int16 of the payload */
  (void)sizeof(char[offsetof(mavlink_manual_control_t, r) -
                    offsetof(mavlink_manual_control_t, x) == 3 * sizeof(int16_t) ? 1 : -1]);
  memcpy(axes, &mc, sizeof(axes));
  for (uint8_t i = 0; i < 4; i++) { /* -1000..1000, throttle (z) 0..1000: else refused */
    if (axes[i] < (i == 2 ? 0 : -1000) || axes[i] > 1000) {
      st->counters.bad_targets++;
      return;
    }
  }
  for (uint8_t i = 0; i < 4; i++) st->stick[i] = (float)axes[i] / 1000.0f;
  st->stick_t_us = st->now_us;
}

static void handle_timesync(fc_state_t *st, const mavlink_message_t *msg) {
  mavlink_timesync_t ts;
  mavlink_msg_timesync_decode(msg, &ts);
  if (ts.tc1 != 0) return; /* a reply to someone else's request */
  ts.tc1 = (int64_t)now_us64(st) * 1000;
  SEND(st, TIMESYNC, &ts);
}

static void handle_message(fc_state_t *st, const mavlink_message_t *msg) {
  st->counters.rx_msgs++;
  switch (msg->msgid) {
    case MAVLINK_MSG_ID_HEARTBEAT:
      if (msg->sysid == sysid(st) && msg->compid != FC_COMP_ID) {
        st->companion_hb_us = st->now_us;
        st->companion_seen = 1;
      }
      break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
      if (mavlink_msg_param_request_list_get_target_system(msg) == sysid(st)) st->param_send_index = 0;
      break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ: handle_param_read(st, msg); break;
    case MAVLINK_MSG_ID_PARAM_SET: handle_param_set(st, msg); break;
    case MAVLINK_MSG_ID_COMMAND_LONG: handle_command_long(st, msg); break;
    case MAVLINK_MSG_ID_COMMAND_INT: handle_command_int(st, msg); break;
    case MAVLINK_MSG_ID_SET_MODE:
      if (mavlink_msg_set_mode_get_target_system(msg) == sysid(st)) {
        uint32_t cm = mavlink_msg_set_mode_get_custom_mode(msg);
        request_mode(st, mode_from_px4((uint8_t)(cm >> 16), (uint8_t)(cm >> 24)));
      }
      break;
    case MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: handle_position_target(st, msg); break;
    case MAVLINK_MSG_ID_VISION_POSITION_ESTIMATE: handle_vision(st, msg); break;
    case MAVLINK_MSG_ID_MANUAL_CONTROL: handle_manual(st, msg); break;
    case MAVLINK_MSG_ID_TIMESYNC: handle_timesync(st, msg); break;
    default: st->counters.rx_unhandled++; break;
  }
}

void fc_mavlink_handle_byte(fc_state_t *st, uint8_t byte) {
  fc_mav_rx_t *rx = &st->mav_rx;
  uint8_t r = mavlink_frame_char_buffer(&rx->msg, &rx->status, byte, 0, 0);
  if (r == MAVLINK_FRAMING_OK) {
    handle_message(st, &rx->msg);
  } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE) {
    st->counters.rx_errors++;
  }
}

/* ---- telemetry ---- */
enum { S_IMU, S_ATT, S_POS, S_MOT, S_SYS, S_HB, S_COUNT };

/* The streams' rates are consecutive parameters, in the order of the S_ streams. */
typedef char fc_stream_rates_are_consecutive[
    (FC_P_SR_ATT_HZ == FC_P_SR_IMU_HZ + S_ATT && FC_P_SR_POS_HZ == FC_P_SR_IMU_HZ + S_POS &&
     FC_P_SR_MOT_HZ == FC_P_SR_IMU_HZ + S_MOT && FC_P_SR_SYS_HZ == FC_P_SR_IMU_HZ + S_SYS) ? 1 : -1];

/* Is stream s due this step? Heartbeat at 1 Hz; the S_SYS stream sends SYS_STATUS,
 * BATTERY_STATUS and EXTENDED_SYS_STATE in turn, so it runs at 3 x SR_SYS_HZ. */
static uint8_t due(fc_state_t *st, uint8_t s, float dt) {
  float hz = s == S_HB ? 1.0f : fc_param_value(&st->params, (uint8_t)(FC_P_SR_IMU_HZ + s));
  if (s == S_SYS) hz *= 3.0f;
  if (!(hz > 0.0f)) return 0;
  /* sched counts periods (dt * hz per step): a multiply instead of a division */
  st->sched_s[s] += dt * hz;
  if (st->sched_s[s] < 1.0f) return 0;
  st->sched_s[s] -= 1.0f;
  if (st->sched_s[s] > 1.0f) st->sched_s[s] = 0.0f; /* fell behind: do not burst */
  return 1;
}

static void send_heartbeat(fc_state_t *st) {
  uint8_t base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED;
  if (st->armed) base |= MAV_MODE_FLAG_SAFETY_ARMED;
  if (st->mode >= FC_MODE_POSCTL) base |= MAV_MODE_FLAG_GUIDED_ENABLED;
  if (st->mode >= FC_MODE_MISSION) base |= MAV_MODE_FLAG_AUTO_ENABLED;
  if (st->mode <= FC_MODE_POSCTL) base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED;
  uint8_t status = st->armed ? MAV_STATE_ACTIVE : MAV_STATE_STANDBY;
  if (!st->est.att_ok) status = MAV_STATE_CALIBRATING;
  if (st->failsafe & (FC_FS_COMPANION_LOST | FC_FS_VISION_LOST | FC_FS_BATTERY_LOW))
    status = st->armed ? MAV_STATE_CRITICAL : status;
  if (st->mode == FC_MODE_MOTOR_LOSS) status = MAV_STATE_EMERGENCY;
  mavlink_heartbeat_t m;
  m.custom_mode = custom_mode(st);
  m.type = MAV_TYPE_QUADROTOR;
  m.autopilot = MAV_AUTOPILOT_PX4;
  m.base_mode = base;
  m.system_status = status;
  m.mavlink_version = 3;
  SEND(st, HEARTBEAT, &m);
}

static void send_sys(fc_state_t *st) {
  uint8_t phase = st->sys_msg_phase++ % 3u;
  uint16_t mv = (uint16_t)fc_clampf(st->battery_v * 1000.0f, 0, 65000);
  int16_t ca = (int16_t)fc_clampf(st->battery_a * 100.0f, -1, 32000);
  union {
    mavlink_sys_status_t sys;
    mavlink_battery_status_t bat;
    mavlink_extended_sys_state_t ext;
  } m;
  memset(&m, 0, sizeof(m));
  if (phase == 0) {
    uint32_t sensors = MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL |
                       MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS |
                       MAV_SYS_STATUS_SENSOR_VISION_POSITION | MAV_SYS_STATUS_SENSOR_BATTERY;
    sensors |= MAV_SYS_STATUS_PREARM_CHECK;
    uint32_t healthy = sensors;
    if (!st->armed && fc_arm_check(st, (fc_mode_t)st->mode) != FC_TEXT_NONE)
      healthy &= ~(uint32_t)MAV_SYS_STATUS_PREARM_CHECK; /* MAVSDK's is_armable; healthy
                                                          * whenever armed (common.xml) */
    if (st->failsafe & FC_FS_IMU_LOST)
      healthy &= ~(uint32_t)(MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL);
    if (!fc_vision_fresh(st)) healthy &= ~(uint32_t)MAV_SYS_STATUS_SENSOR_VISION_POSITION;
    if (st->failsafe & FC_FS_BATTERY_LOW) healthy &= ~(uint32_t)MAV_SYS_STATUS_SENSOR_BATTERY;
    if (st->lost_motor >= 0) healthy &= ~(uint32_t)MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    m.sys.onboard_control_sensors_present = sensors;
    m.sys.onboard_control_sensors_enabled = sensors;
    m.sys.onboard_control_sensors_health = healthy;
    m.sys.voltage_battery = mv;
    m.sys.current_battery = ca;
    m.sys.battery_remaining =
        (int8_t)fc_clampf((st->battery_v / 3.0f - 3.5f) / 0.7f * 100.0f, 0, 100);
    m.sys.errors_comm =
        (uint16_t)(st->counters.rx_errors > 65535u ? 65535u : st->counters.rx_errors);
    SEND(st, SYS_STATUS, &m.sys);
  } else if (phase == 1) {
    m.bat.voltages[0] = mv;
    for (uint8_t i = 1; i < 10; i++) m.bat.voltages[i] = UINT16_MAX;
    m.bat.current_battery = ca;
    m.bat.temperature = INT16_MAX;
    m.bat.current_consumed = -1;
    m.bat.energy_consumed = -1;
    m.bat.battery_remaining = -1;
    m.bat.battery_function = MAV_BATTERY_FUNCTION_ALL;
    m.bat.type = MAV_BATTERY_TYPE_LIPO;
    m.bat.charge_state = MAV_BATTERY_CHARGE_STATE_OK;
    SEND(st, BATTERY_STATUS, &m.bat);
  } else {
    uint8_t landed = MAV_LANDED_STATE_IN_AIR;
    if (!st->armed || st->landed) landed = MAV_LANDED_STATE_ON_GROUND;
    else if (st->mode == FC_MODE_TAKEOFF) landed = MAV_LANDED_STATE_TAKEOFF;
    else if (st->mode == FC_MODE_LAND || st->mode == FC_MODE_MOTOR_LOSS)
      landed = MAV_LANDED_STATE_LANDING;
    m.ext.vtol_state = MAV_VTOL_STATE_MC;
    m.ext.landed_state = landed;
    SEND(st, EXTENDED_SYS_STATE, &m.ext);
  }
}

void fc_mavlink_telemetry(fc_state_t *st, const fc_inputs_t *in, float dt) {
  uint32_t t_ms = st->boot_ms;
  if (in->imu_ok) {
    for (int i = 0; i < 3; i++) {
      st->imu_sum[i] += in->accel_m_s2[i];
      st->imu_sum[3 + i] += in->gyro_rad_s[i];
    }
    st->imu_n++;
  }
  if (due(st, S_HB, dt)) send_heartbeat(st);
  union {
    mavlink_highres_imu_t imu;
    mavlink_attitude_t att;
    mavlink_attitude_quaternion_t attq;
    mavlink_local_position_ned_t pos;
    mavlink_servo_output_raw_t servo;
    mavlink_esc_status_t esc;
  } m;
  if (due(st, S_IMU, dt) && st->imu_n) {
    /* the mean over the interval: what a VIO preintegrator wants at a lower rate */
    memset(&m, 0, sizeof(m));
    float inv_n = 1.0f / (float)st->imu_n;
    float *dst = &m.imu.xacc; /* xacc..zgyro are six consecutive floats on the wire */
    for (uint8_t i = 0; i < 6; i++) dst[i] = st->imu_sum[i] * inv_n;
    m.imu.time_usec = now_us64(st);
    m.imu.abs_pressure = st->baro_pa * 0.01f;
    m.imu.pressure_alt = st->est.baro_init ? fc_estimator_baro_alt_m(st->baro_pa) : 0.0f;
    m.imu.temperature = 25.0f;
    m.imu.fields_updated = 0x1A3Fu;
    SEND(st, HIGHRES_IMU, &m.imu);
    memset(st->imu_sum, 0, sizeof(st->imu_sum));
    st->imu_n = 0;
  }
  if (due(st, S_ATT, dt)) {
    const float *w = st->est.rate_rad_s;
    m.att.time_boot_ms = t_ms;
    fc_quat_to_euler(&st->est.q, &m.att.roll, &m.att.pitch, &m.att.yaw);
    memcpy(&m.att.rollspeed, w, 3 * sizeof(float));
    SEND(st, ATTITUDE, &m.att);
    memset(&m, 0, sizeof(m));
    m.attq.time_boot_ms = t_ms;
    memcpy(&m.attq.q1, &st->est.q, 4 * sizeof(float));
    memcpy(&m.attq.rollspeed, w, 3 * sizeof(float));
    SEND(st, ATTITUDE_QUATERNION, &m.attq);
  }
  if (due(st, S_POS, dt)) {
    m.pos.time_boot_ms = t_ms;
    memcpy(&m.pos.x, st->est.pos, 3 * sizeof(float));
    memcpy(&m.pos.vx, st->est.vel, 3 * sizeof(float));
    SEND(st, LOCAL_POSITION_NED, &m.pos);
  }
  if (due(st, S_MOT, dt)) {
    memset(&m, 0, sizeof(m));
    m.servo.time_usec = (uint32_t)st->now_us;
    uint16_t *pwm = &m.servo.servo1_raw; /* servo1..servo8 are consecutive on the wire */
    for (uint8_t i = 0; i < FC_MOTORS; i++)
      pwm[i] = st->armed ? fc_pwm_us(st->motor_u[i]) : 1000u;
    SEND(st, SERVO_OUTPUT_RAW, &m.servo);
    if (st->esc_rpm_ok) {
      memset(&m, 0, sizeof(m));
      m.esc.time_usec = now_us64(st);
      for (uint8_t i = 0; i < FC_MOTORS; i++) {
        m.esc.rpm[i] = (int32_t)st->esc_rpm[i];
        m.esc.voltage[i] = st->battery_v;
        m.esc.current[i] = st->battery_a * 0.25f;
      }
      SEND(st, ESC_STATUS, &m.esc);
    }
  }
  if (due(st, S_SYS, dt)) send_sys(st);
  /* parameter list: a few per step, only while the ring has room for them */
  for (uint8_t k = 0; k < 4 && st->param_send_index < FC_PARAM_COUNT; k++) {
    if (ring_free(&st->tx) < 40u) break;
    send_param(st, st->param_send_index++);
  }
}
