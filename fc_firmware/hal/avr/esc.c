/* 490 Hz ESC PWM on D9/D10 (Timer1) and D11/D3 (Timer2); see avr_hal.h for the choice. */
#include <avr/io.h>

#include "avr_hal.h"

#define T1_TOP 2040u /* phase-correct, /8: 16e6 / (2 * 8 * 2040) = 490 Hz, 0.5 us per count */

void hal_esc_init(void) {
  DDRB |= _BV(PB1) | _BV(PB2) | _BV(PB3); /* D9, D10, D11 */
  DDRD |= _BV(PD3);                       /* D3 */
  TCCR1A = _BV(COM1A1) | _BV(COM1B1) | _BV(WGM11);
  TCCR1B = _BV(WGM13) | _BV(CS11); /* phase-correct PWM, TOP = ICR1 */
  ICR1 = T1_TOP;
  /* Timer2 phase-correct 8-bit, /64: 16e6 / (64 * 510) = 490 Hz, 4 us per count */
  TCCR2A = _BV(COM2A1) | _BV(COM2B1) | _BV(WGM20);
  TCCR2B = _BV(CS22);
  const uint16_t idle[4] = {1000, 1000, 1000, 1000};
  hal_esc_write(idle);
}

void hal_esc_write(const uint16_t pwm_us[4]) {
  uint16_t us[4];
  for (uint8_t i = 0; i < 4; i++) us[i] = pwm_us[i] < 1000 ? 1000 : (pwm_us[i] > 2000 ? 2000 : pwm_us[i]);
  /* phase-correct, non-inverting: the pin is high for 2 x OCR counts around BOTTOM, so with
   * 0.5 us counts the pulse is OCR1x us, and with Timer2's 4 us counts it is 8 x OCR2x us */
  OCR1A = us[0];
  OCR1B = us[1];
  OCR2A = (uint8_t)(us[2] / 8u);
  OCR2B = (uint8_t)(us[3] / 8u);
}
