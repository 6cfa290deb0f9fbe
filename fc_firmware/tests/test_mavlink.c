/* The FC's MAVLink parser fed valid, corrupted, truncated and oversized frames. */
#include <string.h>

#include "check.h"
#include "fc.h"

static fc_state_t st;
static uint8_t tx[8192];
static size_t tx_n;

static void feed(const uint8_t *b, size_t n) {
  for (size_t i = 0; i < n; i++) fc_rx_byte(&st, b[i], st.now_us);
}

static void drain(void) {
  tx_n = 0;
  uint8_t b;
  while (fc_tx_pop(&st, &b) && tx_n < sizeof(tx)) tx[tx_n++] = b;
}

/* Count valid frames of msgid in what the FC sent (checked with the message's CRC_EXTRA;
 * the FC's own parser only knows the messages it receives). Copies the last payload. */
static int count_tx_crc(uint32_t msgid, uint8_t crc_extra, uint8_t *payload) {
  int n = 0;
  for (size_t i = 0; i + 12 <= tx_n; i++) {
    if (tx[i] != MAVLINK_STX) continue;
    uint8_t len = tx[i + 1];
    if (i + 12u + len > tx_n) break;
    uint32_t id = tx[i + 7] | ((uint32_t)tx[i + 8] << 8) | ((uint32_t)tx[i + 9] << 16);
    if (id != msgid) continue;
    uint16_t crc = crc_calculate(&tx[i + 1], (uint16_t)(9 + len));
    crc_accumulate(crc_extra, &crc);
    if (crc != (uint16_t)(tx[i + 10 + len] | (tx[i + 11 + len] << 8))) continue;
    n++;
    if (payload) {
      memset(payload, 0, 256);
      memcpy(payload, &tx[i + 10], len);
    }
  }
  return n;
}
#define count_tx(NAME, payload) \
  count_tx_crc(MAVLINK_MSG_ID_##NAME, MAVLINK_MSG_ID_##NAME##_CRC, payload)

/* MAVLink's param_id is a 16-byte field: pass a buffer that long, not a short literal */
static const char *param_id(const char *name) {
  static char id[16];
  memset(id, 0, sizeof(id));
  strncpy(id, name, sizeof(id));
  return id;
}

static size_t frame_of(mavlink_message_t *m, uint8_t *out) {
  return mavlink_msg_to_send_buffer(out, m);
}

int main(void) {
  fc_init(&st, NULL);
  st.now_us = 1000;
  uint8_t buf[300];
  mavlink_message_t m;

  /* PARAM_SET -> PARAM_VALUE with the new value */
  mavlink_msg_param_set_pack(1, 191, &m, 1, 1, param_id("POS_KP"), 2.5f, MAV_PARAM_TYPE_REAL32);
  size_t n = frame_of(&m, buf);
  feed(buf, n);
  drain();
  uint8_t reply[256];
  CHECK(count_tx(PARAM_VALUE, reply) == 1);
  mavlink_param_value_t pv;
  memcpy(&pv, reply, sizeof(pv));
  CHECK(pv.param_value == 2.5f);
  CHECK(st.params.value[FC_P_POS_KP] == 2.5f);

  /* every byte of a valid frame flipped in turn: never accepted, never a crash */
  mavlink_msg_param_set_pack(1, 191, &m, 1, 1, param_id("POS_KP"), 3.5f, MAV_PARAM_TYPE_REAL32);
  n = frame_of(&m, buf);
  for (size_t i = 1; i < n; i++) {
    uint8_t bad[300];
    memcpy(bad, buf, n);
    bad[i] ^= 0x5A;
    feed(bad, n);
  }
  CHECK(st.params.value[FC_P_POS_KP] == 2.5f);
  CHECK(st.counters.rx_errors > 0);

  /* truncated frame, then a valid one: the valid one may be lost with it (the C parser does
   * not resynchronise inside a frame) but the one after is handled */
  feed(buf, n / 2);
  mavlink_msg_command_long_pack(1, 191, &m, 1, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0);
  uint8_t cmd[300];
  size_t cn = frame_of(&m, cmd);
  feed(cmd, cn);
  feed(cmd, cn);
  drain();
  CHECK(count_tx(AUTOPILOT_VERSION, NULL) >= 1);

  /* oversized: a header claiming 200 payload bytes (the FC parses up to 128) */
  uint8_t big[220];
  memset(big, 0x11, sizeof(big));
  big[0] = MAVLINK_STX;
  big[1] = 200;
  big[2] = 0;
  feed(big, sizeof(big));
  CHECK(st.mav_rx.status.buffer_overrun > 0 || st.counters.rx_errors > 0);
  feed(cmd, cn);
  drain();
  CHECK(count_tx(AUTOPILOT_VERSION, NULL) == 1);

  /* an unknown command is acked UNSUPPORTED */
  mavlink_msg_command_long_pack(1, 191, &m, 1, 1, 31337, 0, 0, 0, 0, 0, 0, 0, 0);
  n = frame_of(&m, buf);
  feed(buf, n);
  drain();
  CHECK(count_tx(COMMAND_ACK, reply) == 1);
  mavlink_command_ack_t ackm;
  memcpy(&ackm, reply, sizeof(ackm));
  CHECK(ackm.command == 31337 && ackm.result == MAV_RESULT_UNSUPPORTED);

  /* a message for another system is ignored */
  mavlink_msg_command_long_pack(1, 191, &m, 7, 1, MAV_CMD_REQUEST_MESSAGE, 0,
                                MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0);
  n = frame_of(&m, buf);
  feed(buf, n);
  drain();
  CHECK(count_tx(COMMAND_ACK, NULL) == 0);

  /* 64 KB of noise, then a valid command still works */
  uint32_t x = 12345;
  for (int i = 0; i < 65536; i++) {
    x = x * 1103515245u + 12345u;
    uint8_t b = (uint8_t)(x >> 16);
    fc_rx_byte(&st, b, st.now_us);
  }
  feed(cmd, cn);
  feed(cmd, cn);
  drain();
  CHECK(count_tx(AUTOPILOT_VERSION, NULL) >= 1);
  return check_report("test_mavlink");
}
