/*
 * MAVLink configuration of the firmware: the generated Veg dialect headers with
 *  - a 128-byte payload limit (largest frame the FC handles: VISION_POSITION_ESTIMATE, 117),
 *    which halves the parser's RAM; longer frames are counted as overruns and dropped;
 *  - our own message-entry lookup over only the messages the FC receives, so the full
 *    CRC table of common.xml (~1.8 KB, which avr-gcc would place in RAM) is not linked.
 */
#ifndef FC_MAV_H
#define FC_MAV_H

#define MAVLINK_MAX_PAYLOAD_LEN 128
#define MAVLINK_GET_MSG_ENTRY 1
#define MAVLINK_COMM_NUM_BUFFERS 1
/* the FC link is unsigned (DESIGN.md §4): leave the SHA-256 signing code out */
#define MAVLINK_NO_SIGN_PACKET 1
#define MAVLINK_NO_SIGNATURE_CHECK 1

#include "mavlink_types.h"

const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid);

#include "veg/mavlink.h"

#endif
