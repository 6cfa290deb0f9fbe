/* Timer0: 2 ms tick (CTC, /256 prescaler, 16 us per count), the loop tick every
 * 1000 / FC_LOOP_HZ ms, and a microsecond clock. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "avr_hal.h"

#define TICK_US 2000u
#define TICKS_PER_LOOP (1000000u / FC_LOOP_HZ / TICK_US)

static volatile uint32_t ticks; /* 2 ms periods since boot */
static volatile uint8_t tick_flag, tick_div;

void hal_timer_init(void) {
  TCCR0A = _BV(WGM01);            /* CTC */
  OCR0A = 124;                    /* 125 counts x 16 us = 2 ms */
  TCCR0B = _BV(CS02);             /* clk / 256 */
  TIMSK0 = _BV(OCIE0A);
}

ISR(TIMER0_COMPA_vect) {
  ticks++;
  if (++tick_div >= TICKS_PER_LOOP) {
    tick_div = 0;
    tick_flag = 1;
  }
}

uint32_t hal_micros(void) {
  uint32_t t = 0;
  uint8_t c = 0;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    t = ticks;
    c = TCNT0;
    if (TIFR0 & _BV(OCF0A)) { /* the tick is pending but not yet counted */
      t++;
      c = TCNT0;
    }
  }
  return t * TICK_US + (uint32_t)c * 16u; /* wraps after 71.6 min, as fc_time_t does */
}

uint8_t hal_tick_pending(void) {
  uint8_t f = 0;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    f = tick_flag;
    tick_flag = 0;
  }
  return f;
}
