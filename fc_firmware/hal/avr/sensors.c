/*
 * MPU-9250 (I2C 0x68) and BMP280 (I2C 0x76) drivers.
 * MPU-9250 register map rev 1.6: PWR_MGMT_1 0x6B, CONFIG 0x1A (DLPF 92 Hz), GYRO_CONFIG 0x1B
 * (+-2000 dps, 16.4 LSB/(deg/s)), ACCEL_CONFIG 0x1C (+-8 g, 4096 LSB/g), data at 0x3B.
 * Mounting: chip x forward, y left, z up (as printed on the common GY-9250 boards) ->
 * FRD = (x, -y, -z). BMP280 datasheet rev 1.14 sec. 3.11.3 / 8.2: 32-bit compensation.
 */
#include "avr_hal.h"

#define MPU_ADDR 0x68
#define BMP_ADDR 0x76
#define G_M_S2 9.80665f
#define GYRO_SCALE (0.0174532925f / 16.4f)
#define ACCEL_SCALE (G_M_S2 / 4096.0f)

typedef struct {
  uint16_t t1;
  int16_t t2, t3;
  uint16_t p1;
  int16_t p2, p3, p4, p5, p6, p7, p8, p9;
} bmp_cal_t;

/* Calibration constants read once at boot; part of the HAL, not of the flight state. */
static bmp_cal_t cal;

int8_t hal_mpu9250_init(void) {
  uint8_t who = 0;
  if (hal_i2c_read(MPU_ADDR, 0x75, &who, 1) || (who != 0x71 && who != 0x73)) return -1;
  if (hal_i2c_write(MPU_ADDR, 0x6B, 0x01)) return -1; /* clock: PLL */
  if (hal_i2c_write(MPU_ADDR, 0x1A, 0x02)) return -1; /* DLPF 92 Hz, 1 kHz internal rate */
  if (hal_i2c_write(MPU_ADDR, 0x1B, 0x18)) return -1; /* +-2000 dps */
  if (hal_i2c_write(MPU_ADDR, 0x1C, 0x10)) return -1; /* +-8 g */
  if (hal_i2c_write(MPU_ADDR, 0x1D, 0x02)) return -1; /* accel DLPF 92 Hz */
  return 0;
}

int8_t hal_mpu9250_read(float gyro_rad_s[3], float accel_m_s2[3]) {
  uint8_t b[14];
  if (hal_i2c_read(MPU_ADDR, 0x3B, b, 14)) return -1;
  int16_t raw[7];
  for (uint8_t i = 0; i < 7; i++) raw[i] = (int16_t)((b[2 * i] << 8) | b[2 * i + 1]);
  accel_m_s2[0] = raw[0] * ACCEL_SCALE;
  accel_m_s2[1] = -raw[1] * ACCEL_SCALE;
  accel_m_s2[2] = -raw[2] * ACCEL_SCALE;
  gyro_rad_s[0] = raw[4] * GYRO_SCALE;
  gyro_rad_s[1] = -raw[5] * GYRO_SCALE;
  gyro_rad_s[2] = -raw[6] * GYRO_SCALE;
  return 0;
}

int8_t hal_bmp280_init(void) {
  uint8_t id = 0, c[24];
  if (hal_i2c_read(BMP_ADDR, 0xD0, &id, 1) || id != 0x58) return -1;
  if (hal_i2c_read(BMP_ADDR, 0x88, c, 24)) return -1;
  uint16_t *dst = (uint16_t *)&cal;
  for (uint8_t i = 0; i < 12; i++) dst[i] = (uint16_t)(c[2 * i] | (c[2 * i + 1] << 8));
  if (hal_i2c_write(BMP_ADDR, 0xF5, 0x08)) return -1; /* standby 0.5 ms, IIR filter 4 */
  if (hal_i2c_write(BMP_ADDR, 0xF4, 0x2F)) return -1; /* temp x1, pressure x4, normal mode */
  return 0;
}

int8_t hal_bmp280_read(float *pa) {
  uint8_t b[6];
  if (hal_i2c_read(BMP_ADDR, 0xF7, b, 6)) return -1;
  int32_t adc_p = ((int32_t)b[0] << 12) | ((int32_t)b[1] << 4) | (b[2] >> 4);
  int32_t adc_t = ((int32_t)b[3] << 12) | ((int32_t)b[4] << 4) | (b[5] >> 4);
  int32_t v1 = ((((adc_t >> 3) - ((int32_t)cal.t1 << 1))) * cal.t2) >> 11;
  int32_t v2 = (((((adc_t >> 4) - (int32_t)cal.t1) * ((adc_t >> 4) - (int32_t)cal.t1)) >> 12) *
                cal.t3) >> 14;
  int32_t t_fine = v1 + v2;
  /* datasheet 8.2, 32-bit pressure compensation */
  int32_t x1 = (t_fine >> 1) - 64000;
  int32_t x2 = (((x1 >> 2) * (x1 >> 2)) >> 11) * cal.p6;
  x2 = x2 + ((x1 * cal.p5) << 1);
  x2 = (x2 >> 2) + ((int32_t)cal.p4 << 16);
  x1 = (((cal.p3 * (((x1 >> 2) * (x1 >> 2)) >> 13)) >> 3) + (((int32_t)cal.p2 * x1) >> 1)) >> 18;
  x1 = ((32768 + x1) * (int32_t)cal.p1) >> 15;
  if (x1 == 0) return -1;
  uint32_t p = (((uint32_t)(((int32_t)1048576) - adc_p) - (uint32_t)(x2 >> 12))) * 3125u;
  p = p < 0x80000000u ? (p << 1) / (uint32_t)x1 : (p / (uint32_t)x1) * 2u;
  x1 = (cal.p9 * (int32_t)(((p >> 3) * (p >> 3)) >> 13)) >> 12;
  x2 = ((int32_t)(p >> 2) * cal.p8) >> 13;
  *pa = (float)((int32_t)p + ((x1 + x2 + cal.p7) >> 4));
  return 0;
}
