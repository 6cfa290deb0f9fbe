/* TWI master at 400 kHz with bounded waits (a dead sensor returns an error, never hangs). */
#include <avr/io.h>
#include <util/twi.h>

#include "avr_hal.h"

#define I2C_SPIN_LIMIT 2000u /* ~ 250 us at 16 MHz per bus phase */

void hal_i2c_init(void) {
  TWSR = 0;
  TWBR = 12; /* (16e6 / 400e3 - 16) / 2 */
  TWCR = _BV(TWEN);
}

static int8_t wait_int(void) {
  uint16_t n = 0;
  while (!(TWCR & _BV(TWINT))) {
    if (++n > I2C_SPIN_LIMIT) return -1;
  }
  return 0;
}

static int8_t start(uint8_t addr_rw) {
  TWCR = _BV(TWINT) | _BV(TWSTA) | _BV(TWEN);
  if (wait_int()) return -1;
  uint8_t s = TW_STATUS;
  if (s != TW_START && s != TW_REP_START) return -2;
  TWDR = addr_rw;
  TWCR = _BV(TWINT) | _BV(TWEN);
  if (wait_int()) return -1;
  s = TW_STATUS;
  return (s == TW_MT_SLA_ACK || s == TW_MR_SLA_ACK) ? 0 : -3;
}

static void stop(void) { TWCR = _BV(TWINT) | _BV(TWSTO) | _BV(TWEN); }

static int8_t send(uint8_t b) {
  TWDR = b;
  TWCR = _BV(TWINT) | _BV(TWEN);
  if (wait_int()) return -1;
  return TW_STATUS == TW_MT_DATA_ACK ? 0 : -4;
}

int8_t hal_i2c_write(uint8_t addr, uint8_t reg, uint8_t value) {
  int8_t r = start((uint8_t)(addr << 1));
  if (!r) r = send(reg);
  if (!r) r = send(value);
  stop();
  return r;
}

int8_t hal_i2c_read(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n) {
  int8_t r = start((uint8_t)(addr << 1));
  if (!r) r = send(reg);
  if (!r) r = start((uint8_t)((addr << 1) | 1));
  for (uint8_t i = 0; !r && i < n; i++) {
    TWCR = _BV(TWINT) | _BV(TWEN) | (i + 1 < n ? _BV(TWEA) : 0);
    if (wait_int()) {
      r = -1;
      break;
    }
    buf[i] = TWDR;
  }
  stop();
  return r;
}
