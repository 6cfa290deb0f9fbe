/* UART0 at 500000 baud with interrupt-driven receive ring and transmit from the core's ring. */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "avr_hal.h"

#define RX_SIZE 64u /* power of two; the loop drains it every pass (inbound ~3 kB/s) */

/* ISR-shared state: the receive ring and a pointer to the core's TX ring. These are the
 * HAL's only globals; the flight state itself lives in the one fc_state_t. */
static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint8_t rx_head, rx_tail, rx_overflow;
static fc_tx_ring_t *volatile tx_ring;

void hal_uart_init(void) {
  UCSR0A = _BV(U2X0);
  UBRR0 = 3; /* 16e6 / (8 * (3 + 1)) = 500000: 0 % error */
  UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
  UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
}

ISR(USART_RX_vect) {
  uint8_t b = UDR0;
  uint8_t next = (uint8_t)((rx_head + 1u) & (RX_SIZE - 1u));
  if (next == rx_tail) {
    rx_overflow++;
    return;
  }
  rx_buf[rx_head] = b;
  rx_head = next;
}

int hal_uart_read(uint8_t *byte) {
  if (rx_tail == rx_head) return 0;
  *byte = rx_buf[rx_tail];
  rx_tail = (uint8_t)((rx_tail + 1u) & (RX_SIZE - 1u));
  return 1;
}

uint8_t hal_uart_rx_overflows(void) { return rx_overflow; }

ISR(USART_UDRE_vect) {
  fc_tx_ring_t *r = tx_ring;
  if (!r || r->head == r->tail) {
    UCSR0B &= (uint8_t)~_BV(UDRIE0);
    return;
  }
  fc_ring_idx_t t = r->tail;
  UDR0 = r->buf[t];
  r->tail = (fc_ring_idx_t)(t + 1u == FC_TX_RING_SIZE ? 0u : t + 1u);
}

void hal_uart_kick(fc_state_t *st) {
  tx_ring = &st->tx;
  if (st->tx.head != st->tx.tail) UCSR0B |= _BV(UDRIE0);
}
