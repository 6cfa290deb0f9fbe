/* Battery voltage on A0 through a 10k/3.3k divider (assumed), and the EEPROM store. */
#include <avr/eeprom.h>
#include <avr/io.h>

#include "avr_hal.h"

#define DIVIDER_RATIO (13.3f / 3.3f)
#define VREF 5.0f
#define EE_ADDR ((uint8_t *)0)

/* EEPROM writer state (HAL-private): a snapshot would cost 200 B of the 2 KB of RAM, so the
 * blob is serialised again for each byte written; a change meanwhile restarts the write. */
static const fc_params_t *ee_src;
static uint16_t ee_next = FC_PARAM_STORE_BYTES;

void hal_adc_init(void) {
  ADMUX = _BV(REFS0);                                 /* AVcc reference, channel 0 */
  ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0); /* /128: 125 kHz */
  ADCSRA |= _BV(ADSC);
}

float hal_battery_volts(void) {
  /* non-blocking: read the conversion started last loop, start the next one */
  if (ADCSRA & _BV(ADSC)) return -1.0f;
  uint16_t raw = ADC;
  ADCSRA |= _BV(ADSC);
  return (float)raw * (VREF / 1023.0f) * DIVIDER_RATIO;
}

int8_t hal_params_load(fc_params_t *p) {
  uint8_t blob[FC_PARAM_STORE_BYTES]; /* on the stack, once, before the loop starts */
  eeprom_read_block(blob, EE_ADDR, FC_PARAM_STORE_BYTES);
  return fc_params_deserialize(p, blob) == 0 ? 0 : -1;
}

void hal_params_queue_save(const fc_params_t *p) {
  ee_src = p;
  ee_next = 0;
}

/* One byte per pass, only when the EEPROM is idle: a byte write takes 3.4 ms, so the loop
 * never waits on it (eeprom_update_byte skips bytes that are already equal). */
void hal_params_service(void) {
  if (ee_next >= FC_PARAM_STORE_BYTES || !ee_src || !eeprom_is_ready()) return;
  eeprom_update_byte(EE_ADDR + ee_next, fc_params_blob_byte(ee_src, ee_next));
  ee_next++;
}
