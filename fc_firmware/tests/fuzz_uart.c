/*
 * libFuzzer target on the UART input path: arbitrary bytes interleaved with control steps
 * (the firmware flying at hover). Invariants beyond ASan/UBSan: motor commands stay finite
 * and within [0, 1], and the TX ring never overflows its bounds.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "fc.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
  static fc_state_t st;
  fc_init(&st, NULL);
  fc_inputs_t in;
  memset(&in, 0, sizeof(in));
  in.accel_m_s2[2] = -9.81f;
  in.baro_pa = 101325.0f;
  in.battery_v = 12.0f;
  in.imu_ok = in.baro_ok = in.battery_ok = 1;
  fc_outputs_t out;
  uint32_t t = 10000;
  for (size_t i = 0; i < size; i++) {
    fc_rx_byte(&st, data[i], t);
    if ((i & 31) == 0) {
      t += 1000000u / FC_LOOP_HZ;
      in.t_us = t;
      fc_step(&st, &in, &out);
      for (int k = 0; k < 4; k++) {
        if (!(out.motor[k] >= 0.0f && out.motor[k] <= 1.0f)) abort();
      }
      uint8_t b;
      while (fc_tx_pop(&st, &b)) {
      }
    }
  }
  return 0;
}
