/*
 * ATmega328P hardware layer (Arduino Nano, 16 MHz): UART ring buffers, loop timer, ESC
 * outputs, I2C sensor drivers, ADC battery monitor, incremental EEPROM writer.
 *
 * ESC outputs: 490 Hz standard PWM (1000-2000 us), MultiWii's choice on this chip: Timer1
 * (16-bit, phase-correct, 0.5 us steps) drives D9/D10, Timer2 (8-bit, phase-correct, 8 us
 * steps) drives D3/D11. Every hobby ESC accepts it; OneShot125 would need 16-bit resolution on
 * all four pins, which the 328P's single 16-bit timer cannot give without jittery software
 * pulses. Timer0 makes the loop tick (FC_LOOP_HZ) and the microsecond clock.
 * Motor order: 0 -> D9, 1 -> D10, 2 -> D11, 3 -> D3.
 */
#ifndef AVR_HAL_H
#define AVR_HAL_H

#include <stdint.h>

#include "fc.h"

void hal_uart_init(void);             /* 500000 baud 8N1 (exact at 16 MHz with U2X) */
int hal_uart_read(uint8_t *byte);     /* 1 if a byte was waiting */
void hal_uart_kick(fc_state_t *st);   /* start transmitting the core's TX ring */
uint8_t hal_uart_rx_overflows(void);

void hal_timer_init(void);
uint32_t hal_micros(void);
uint8_t hal_tick_pending(void);       /* 1 once per loop period (consumes the tick) */

void hal_esc_init(void);
void hal_esc_write(const uint16_t pwm_us[4]);

void hal_i2c_init(void);
/* 0 on success. The transfer gives up after a bounded wait: a missing sensor never hangs. */
int8_t hal_i2c_write(uint8_t addr, uint8_t reg, uint8_t value);
int8_t hal_i2c_read(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n);

int8_t hal_mpu9250_init(void);
int8_t hal_mpu9250_read(float gyro_rad_s[3], float accel_m_s2[3]);
int8_t hal_bmp280_init(void);
int8_t hal_bmp280_read(float *pa);

void hal_adc_init(void);
float hal_battery_volts(void);

/* EEPROM parameter store: load at boot, then write changed bytes one per loop. */
int8_t hal_params_load(fc_params_t *p);
void hal_params_queue_save(const fc_params_t *p);
void hal_params_service(void);

#endif
