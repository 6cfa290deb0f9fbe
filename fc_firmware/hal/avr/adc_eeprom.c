/* Battery voltage on A0 through a 10k/3.3k divider (assumed), and the EEPROM store. */
#include <avr/eeprom.h>
#include <avr/io.h>

#include "avr_hal.h"

#define DIVIDER_RATIO (13.3f / 3.3f)
#define VREF 5.0f
#define EE_ADDR ((uint8_t *)0)

/* EEPROM writer state: the blob being written and how far it got (HAL-private). */
static uint8_t ee_blob[FC_PARAM_STORE_BYTES];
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
  eeprom_read_block(ee_blob, EE_ADDR, FC_PARAM_STORE_BYTES);
  return fc_params_deserialize(p, ee_blob) == 0 ? 0 : -1;
}

void hal_params_queue_save(const fc_params_t *p) {
  fc_params_serialize(p, ee_blob);
  ee_next = 0;
}

/* One byte per loop: a byte write takes 3.4 ms, under the 4 ms loop, so the loop never
 * waits on the EEPROM (eeprom_update_byte skips bytes that are already equal). */
void hal_params_service(void) {
  if (ee_next >= FC_PARAM_STORE_BYTES || !eeprom_is_ready()) return;
  eeprom_update_byte(EE_ADDR + ee_next, ee_blob[ee_next]);
  ee_next++;
}
