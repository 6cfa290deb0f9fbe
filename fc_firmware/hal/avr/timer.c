/* Timer0: 250 Hz loop tick (CTC, /256 prescaler, 16 us per count) and a microsecond clock. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#include "avr_hal.h"

static volatile uint32_t ticks; /* 4 ms periods since boot */
static volatile uint8_t tick_flag;

void hal_timer_init(void) {
  TCCR0A = _BV(WGM01);            /* CTC */
  OCR0A = 249;                    /* 250 counts x 16 us = 4 ms */
  TCCR0B = _BV(CS02);             /* clk / 256 */
  TIMSK0 = _BV(OCIE0A);
}

ISR(TIMER0_COMPA_vect) {
  ticks++;
  tick_flag = 1;
}

uint32_t hal_micros(void) {
  uint32_t t;
  uint8_t c;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    t = ticks;
    c = TCNT0;
    if (TIFR0 & _BV(OCF0A)) { /* the tick is pending but not yet counted */
      t++;
      c = TCNT0;
    }
  }
  return t * 4000u + (uint32_t)c * 16u; /* wraps after 71.6 min, as fc_time_t does */
}

uint8_t hal_tick_pending(void) {
  uint8_t f;
  ATOMIC_BLOCK(ATOMIC_RESTORESTATE) {
    f = tick_flag;
    tick_flag = 0;
  }
  return f;
}
