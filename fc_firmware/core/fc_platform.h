/*
 * Platform hooks the portable core needs, selected by the build (one header per HAL):
 *   FC_ROM                 qualifier for constant tables kept in flash (PROGMEM on AVR)
 *   FC_ROM_FLOAT(p)        read a float from such a table
 *   FC_ROM_BYTE(p)         read a byte from such a table
 *   FC_TX_RING_SIZE        bytes in the core's outgoing UART ring (power of two <= 256 on AVR)
 * The AVR build passes -include hal/avr/fc_platform_avr.h; everything else gets these
 * defaults, so core/ never includes an AVR header itself.
 */
#ifndef FC_PLATFORM_H
#define FC_PLATFORM_H

#ifndef FC_ROM
#define FC_ROM
#define FC_ROM_FLOAT(p) (*(p))
#define FC_ROM_BYTE(p) (*(p))
#endif

#ifndef FC_TX_RING_SIZE
#define FC_TX_RING_SIZE 2048u
#endif

#endif
