/*
 * The parameter table: declared once (X-macro), served by the MAVLink PARAM protocol,
 * persisted by the HAL (EEPROM on AVR, a file on the host). Style: PX4 module.yaml /
 * ArduPilot @Param — name (<= 16 chars), type, default, min, max, unit, description.
 *
 * Values live in RAM as floats; INT parameters are whole numbers and are exchanged with
 * C-cast encoding (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST), as ArduPilot does.
 */
#ifndef FC_PARAMS_H
#define FC_PARAMS_H

#include <stdint.h>

#include "fc_platform.h"
#include "gains.h"

#define FC_PT_FLOAT 0
#define FC_PT_INT 1

/* X(NAME, type, default, min, max, unit, description) */
#define FC_PARAM_TABLE(X) \
  X(SYSID_THISMAV, FC_PT_INT, 1, 1, 250, "", "MAVLink system id of the vehicle") \
  X(ATT_CTRL, FC_PT_INT, 0, 0, 2, "", "Attitude controller: 0 LQR, 1 PID, 2 FBL+PD") \
  X(LQR_PRESET, FC_PT_INT, 0, 0, 1, "", "LQR gains: 0 veg (saturation-aware), 1 paper Q/R") \
  X(PID_RP_P, FC_PT_FLOAT, 2.5f, 0, 50, "N.m/rad", "PID roll/pitch P (paper preset)") \
  X(PID_RP_I, FC_PT_FLOAT, 0.3f, 0, 50, "N.m/(rad.s)", "PID roll/pitch I") \
  X(PID_RP_D, FC_PT_FLOAT, 0.6f, 0, 10, "N.m.s/rad", "PID roll/pitch D") \
  X(PID_Y_P, FC_PT_FLOAT, 1.8f, 0, 50, "N.m/rad", "PID yaw P") \
  X(PID_Y_I, FC_PT_FLOAT, 0.2f, 0, 50, "N.m/(rad.s)", "PID yaw I") \
  X(PID_Y_D, FC_PT_FLOAT, 0.4f, 0, 10, "N.m.s/rad", "PID yaw D") \
  X(PID_I_MAX, FC_PT_FLOAT, 0.2f, 0, 2, "N.m", "PID integrator limit") \
  X(FBL_RP_KP, FC_PT_FLOAT, 400.0f, 0, 5000, "1/s2", "FBL+PD roll/pitch angle gain") \
  X(FBL_RP_KD, FC_PT_FLOAT, 40.0f, 0, 500, "1/s", "FBL+PD roll/pitch rate gain") \
  X(FBL_Y_KP, FC_PT_FLOAT, 64.0f, 0, 5000, "1/s2", "FBL+PD yaw angle gain") \
  X(FBL_Y_KD, FC_PT_FLOAT, 16.0f, 0, 500, "1/s", "FBL+PD yaw rate gain") \
  X(TILT_MAX_DEG, FC_PT_FLOAT, 30.0f, 5, 60, "deg", "Largest tilt the position loop asks") \
  X(POS_KP, FC_PT_FLOAT, 3.0f, 0, 20, "1/s2", "Horizontal position gain") \
  X(POS_KD, FC_PT_FLOAT, 3.0f, 0, 20, "1/s", "Horizontal velocity gain") \
  X(POS_KI, FC_PT_FLOAT, 1.0f, 0, 10, "1/s2", "Horizontal velocity integral gain") \
  X(POS_VEL_MAX, FC_PT_FLOAT, 2.0f, 0.1f, 10, "m/s", "Horizontal speed limit") \
  X(Z_KP, FC_PT_FLOAT, 6.0f, 0, 30, "1/s2", "Vertical position gain") \
  X(Z_KD, FC_PT_FLOAT, 5.0f, 0, 30, "1/s", "Vertical velocity gain") \
  X(Z_KI, FC_PT_FLOAT, 2.0f, 0, 20, "1/s2", "Vertical velocity integral (hover thrust)") \
  X(Z_VEL_MAX, FC_PT_FLOAT, 1.5f, 0.1f, 5, "m/s", "Vertical speed limit") \
  X(MASS_KG, FC_PT_FLOAT, FC_AF_MASS_KG, 0.05f, 10, "kg", "Vehicle mass") \
  X(AHRS_KP, FC_PT_FLOAT, 1.0f, 0, 20, "rad/s", "Mahony proportional gain") \
  X(AHRS_KI, FC_PT_FLOAT, 0.05f, 0, 5, "rad/s2", "Mahony gyro-bias gain") \
  X(AHRS_YAW_K, FC_PT_FLOAT, 1.0f, 0, 20, "1/s", "Vision yaw correction gain") \
  X(EST_VIS_KP, FC_PT_FLOAT, 0.6f, 0, 1, "", "Vision position gain per update") \
  X(EST_VIS_KV, FC_PT_FLOAT, 2.0f, 0, 20, "1/s", "Vision velocity gain per update") \
  X(EST_VIS_KB, FC_PT_FLOAT, 0.5f, 0, 10, "1/s2", "Accel bias gain per vision update") \
  X(EST_BARO_K, FC_PT_FLOAT, 0.05f, 0, 1, "", "Baro altitude gain per step") \
  X(EST_VIS_LAG_MS, FC_PT_FLOAT, 0, 0, 150, "ms", "Extra vision latency added to stamps") \
  X(VIS_TIMEOUT_S, FC_PT_FLOAT, 0.5f, 0.1f, 5, "s", "Vision lost after this silence") \
  X(FS_HB_TIMEOUT, FC_PT_FLOAT, 1.0f, 0.2f, 10, "s", "Companion heartbeat lost after") \
  X(FS_HOLD_S, FC_PT_FLOAT, 5.0f, 0, 60, "s", "Hold before landing on link loss") \
  X(BAT_LOW_V, FC_PT_FLOAT, 10.5f, 0, 30, "V", "Land below this battery voltage") \
  X(BAT_ARM_V, FC_PT_FLOAT, 11.0f, 0, 30, "V", "Refuse to arm below this voltage") \
  X(LAND_SPEED, FC_PT_FLOAT, 0.5f, 0.1f, 3, "m/s", "Descent speed when landing") \
  X(TKO_SPEED, FC_PT_FLOAT, 0.8f, 0.1f, 3, "m/s", "Climb speed on takeoff") \
  X(TKO_ALT_M, FC_PT_FLOAT, 1.0f, 0.2f, 20, "m", "Default takeoff altitude") \
  X(ARM_TILT_DEG, FC_PT_FLOAT, 20.0f, 1, 90, "deg", "Refuse to arm when tilted more") \
  X(ML_DESC_SPD, FC_PT_FLOAT, 0.5f, 0.1f, 3, "m/s", "Descent speed in motor-loss mode") \
  X(SR_IMU_HZ, FC_PT_FLOAT, 100, 0, 100, "Hz", "HIGHRES_IMU stream rate (<= loop rate)") \
  X(SR_ATT_HZ, FC_PT_FLOAT, 50, 0, 100, "Hz", "ATTITUDE(_QUATERNION) stream rate") \
  X(SR_POS_HZ, FC_PT_FLOAT, 30, 0, 100, "Hz", "LOCAL_POSITION_NED stream rate") \
  X(SR_MOT_HZ, FC_PT_FLOAT, 50, 0, 100, "Hz", "SERVO_OUTPUT_RAW and ESC_STATUS rate") \
  X(SR_SYS_HZ, FC_PT_FLOAT, 2, 0, 50, "Hz", "SYS_STATUS, BATTERY, EXT_STATE rate")

enum {
#define FC_PARAM_ENUM(name, type, def, lo, hi, unit, desc) FC_P_##name,
  FC_PARAM_TABLE(FC_PARAM_ENUM)
#undef FC_PARAM_ENUM
  FC_PARAM_COUNT
};

/* Every name fits MAVLink's 16-byte param_id. */
#define FC_PARAM_NAME_CHECK(name, type, def, lo, hi, unit, desc) \
  typedef char fc_param_name_fits_##name[(sizeof(#name) <= 17) ? 1 : -1];
FC_PARAM_TABLE(FC_PARAM_NAME_CHECK)
#undef FC_PARAM_NAME_CHECK

typedef struct {
  float value[FC_PARAM_COUNT];
} fc_params_t;

/* Blob written to persistent storage: magic, count, values, CRC-16 (X.25). */
#define FC_PARAM_STORE_MAGIC 0x5647u /* "VG" */
#define FC_PARAM_STORE_BYTES (2u + 2u + 4u * FC_PARAM_COUNT + 2u)

void fc_params_defaults(fc_params_t *p);
/* Index of a name (NUL- or 16-char-terminated), or -1. */
int fc_params_find(const char *name);
/* Copy a parameter's name into out[17] (NUL-terminated). */
void fc_params_name(int index, char out[17]);
uint8_t fc_params_type(int index);
float fc_params_min(int index);
float fc_params_max(int index);
float fc_params_default(int index);
/* 0 on success; -1 unknown index; -2 out of range, NaN/inf or not whole for INT. */
int fc_params_set(fc_params_t *p, int index, float value);
void fc_params_serialize(const fc_params_t *p, uint8_t out[FC_PARAM_STORE_BYTES]);
/* Byte i of the serialised blob, computed without a buffer (for RAM-starved writers). */
uint8_t fc_params_blob_byte(const fc_params_t *p, uint16_t i);
/* 0 if the blob was valid and loaded; otherwise p is left at defaults and -1 returned.
 * Values out of the current ranges are reset to defaults (a table from another version). */
int fc_params_deserialize(fc_params_t *p, const uint8_t in[FC_PARAM_STORE_BYTES]);

/* A parameter's value. Through a function, not an inline array read: on the AVR the state
 * sits at a fixed address and an inline read costs four 4-byte LDS per use; the call costs
 * one LDI and one CALL and leaves the value where the next float operation wants it
 * (-250 B of flash over the core's 42 reads). */
float fc_param_value(const fc_params_t *p, uint8_t index);
#define FC_PARAM(st, name) fc_param_value(&(st)->params, FC_P_##name)

#endif
