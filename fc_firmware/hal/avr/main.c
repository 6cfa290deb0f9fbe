/* Arduino Nano main loop: sensors -> fc_step -> ESCs, UART both ways, EEPROM in the gaps. */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>

#include "avr_hal.h"

static fc_state_t st; /* the one flight state */

int main(void) {
  wdt_enable(WDTO_60MS); /* a hung loop resets the FC: ESCs see no pulses and stop */
  hal_esc_init();
  hal_uart_init();
  hal_timer_init();
  hal_i2c_init();
  hal_adc_init();
  fc_params_t params;
  int8_t loaded = hal_params_load(&params);
  fc_init(&st, loaded == 0 ? &params : 0);
  int8_t imu_ok = hal_mpu9250_init() == 0;
  int8_t baro_ok = hal_bmp280_init() == 0;
  sei();
  fc_inputs_t in;
  fc_outputs_t out;
  uint8_t baro_div = 0;
  for (;;) {
    uint8_t byte;
    while (hal_uart_read(&byte)) fc_rx_byte(&st, byte, hal_micros());
    hal_params_service();
    if (!hal_tick_pending()) continue;
    wdt_reset();
    in.t_us = hal_micros();
    in.imu_ok = imu_ok && hal_mpu9250_read(in.gyro_rad_s, in.accel_m_s2) == 0;
    in.baro_ok = 0;
    if (baro_ok && ++baro_div >= FC_LOOP_HZ / 50) { /* 50 Hz: BMP280 at x4 oversampling */
      baro_div = 0;
      in.baro_ok = hal_bmp280_read(&in.baro_pa) == 0;
    }
    float v = hal_battery_volts();
    in.battery_ok = v > 0.0f;
    if (in.battery_ok) in.battery_v = v;
    in.battery_a = 0.0f;
    in.esc_ok = 0; /* PWM ESCs report no rpm; the companion's FDI degrades to the IMU */
    fc_step(&st, &in, &out);
    hal_esc_write(out.pwm_us);
    if (out.params_dirty) hal_params_queue_save(&st.params);
    hal_uart_kick(&st);
  }
}
