/* Platform hooks for the ATmega328P build (force-included by the AVR Makefile rules). */
#ifndef FC_PLATFORM_AVR_H
#define FC_PLATFORM_AVR_H

#include <avr/pgmspace.h>

#define FC_ROM PROGMEM
#define FC_ROM_FLOAT(p) pgm_read_float(p)
#define FC_ROM_BYTE(p) pgm_read_byte(p)
#define FC_ROM_PTR(p) pgm_read_word(p)
/* 2 KB of RAM: the outgoing UART ring holds one telemetry burst (a few frames). */
#define FC_TX_RING_SIZE 160u

#endif
