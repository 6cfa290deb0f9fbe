/* Parameter table storage and validation (see fc_params.h). */
#include "fc_params.h"

#include <string.h>

#include "fc_util.h"

#define FC_PARAM_NAME_STR(name, type, def, lo, hi, unit, desc) \
  static const char fc_pname_##name[] FC_ROM = #name;
FC_PARAM_TABLE(FC_PARAM_NAME_STR)
#undef FC_PARAM_NAME_STR

static const char *const fc_param_names[FC_PARAM_COUNT] FC_ROM = {
#define FC_PARAM_NAME_PTR(name, type, def, lo, hi, unit, desc) fc_pname_##name,
    FC_PARAM_TABLE(FC_PARAM_NAME_PTR)
#undef FC_PARAM_NAME_PTR
};

typedef struct {
  float def, lo, hi;
} fc_param_range_t;

static const fc_param_range_t fc_param_ranges[FC_PARAM_COUNT] FC_ROM = {
#define FC_PARAM_RANGE(name, type, def, lo, hi, unit, desc) {(float)(def), (float)(lo), (float)(hi)},
    FC_PARAM_TABLE(FC_PARAM_RANGE)
#undef FC_PARAM_RANGE
};

static const uint8_t fc_param_types[FC_PARAM_COUNT] FC_ROM = {
#define FC_PARAM_TYPE(name, type, def, lo, hi, unit, desc) (uint8_t)(type),
    FC_PARAM_TABLE(FC_PARAM_TYPE)
#undef FC_PARAM_TYPE
};

static const char *name_ptr(int index) {
#ifdef FC_ROM_PTR
  return (const char *)FC_ROM_PTR(&fc_param_names[index]);
#else
  return fc_param_names[index];
#endif
}

void fc_params_defaults(fc_params_t *p) {
  for (int i = 0; i < FC_PARAM_COUNT; i++) p->value[i] = fc_params_default(i);
}

void fc_params_name(int index, char out[17]) {
  const char *s = name_ptr(index);
  uint8_t i = 0;
  for (; i < 16; i++) {
    char c = (char)FC_ROM_BYTE(&s[i]);
    out[i] = c;
    if (c == '\0') break;
  }
  out[16] = '\0';
}

int fc_params_find(const char *name) {
  for (int i = 0; i < FC_PARAM_COUNT; i++) {
    const char *s = name_ptr(i);
    uint8_t k = 0;
    for (; k < 16; k++) {
      char a = (char)FC_ROM_BYTE(&s[k]);
      if (a != name[k]) break;
      if (a == '\0') return i;
    }
    if (k == 16) return i; /* 16-character names carry no terminator in param_id */
  }
  return -1;
}

uint8_t fc_params_type(int index) { return FC_ROM_BYTE(&fc_param_types[index]); }
float fc_params_min(int index) { return FC_ROM_FLOAT(&fc_param_ranges[index].lo); }
float fc_params_default(int index) { return FC_ROM_FLOAT(&fc_param_ranges[index].def); }
float fc_params_max(int index) { return FC_ROM_FLOAT(&fc_param_ranges[index].hi); }

static int valid_value(int index, float value) {
  if (!fc_finitef(value)) return 0;
  if (value < fc_params_min(index) || value > fc_params_max(index)) return 0;
  if (fc_params_type(index) == FC_PT_INT && (float)(int32_t)value != value) return 0;
  return 1;
}

int fc_params_set(fc_params_t *p, int index, float value) {
  if (index < 0 || index >= FC_PARAM_COUNT) return -1;
  if (!valid_value(index, value)) return -2;
  p->value[index] = value;
  return 0;
}

uint8_t fc_params_blob_byte(const fc_params_t *p, uint16_t i) {
  uint16_t n = FC_PARAM_COUNT;
  if (i == 0) return (uint8_t)(FC_PARAM_STORE_MAGIC & 0xFF);
  if (i == 1) return (uint8_t)(FC_PARAM_STORE_MAGIC >> 8);
  if (i == 2) return (uint8_t)(n & 0xFF);
  if (i == 3) return (uint8_t)(n >> 8);
  if (i < FC_PARAM_STORE_BYTES - 2u) return ((const uint8_t *)p->value)[i - 4u];
  uint16_t crc = 0xFFFF; /* CRC-16/X.25 over bytes 0 .. end-2, as fc_crc16_x25 */
  for (uint16_t k = 0; k < FC_PARAM_STORE_BYTES - 2u; k++) {
    uint8_t t = (uint8_t)(fc_params_blob_byte(p, k) ^ (uint8_t)(crc & 0xFF));
    t ^= (uint8_t)(t << 4);
    crc = (uint16_t)((crc >> 8) ^ ((uint16_t)t << 8) ^ ((uint16_t)t << 3) ^ (t >> 4));
  }
  return i == FC_PARAM_STORE_BYTES - 2u ? (uint8_t)(crc & 0xFF) : (uint8_t)(crc >> 8);
}

void fc_params_serialize(const fc_params_t *p, uint8_t out[FC_PARAM_STORE_BYTES]) {
  uint16_t n = FC_PARAM_COUNT;
  out[0] = (uint8_t)(FC_PARAM_STORE_MAGIC & 0xFF);
  out[1] = (uint8_t)(FC_PARAM_STORE_MAGIC >> 8);
  out[2] = (uint8_t)(n & 0xFF);
  out[3] = (uint8_t)(n >> 8);
  memcpy(&out[4], p->value, 4u * FC_PARAM_COUNT);
  uint16_t crc = fc_crc16_x25(out, FC_PARAM_STORE_BYTES - 2u);
  out[FC_PARAM_STORE_BYTES - 2u] = (uint8_t)(crc & 0xFF);
  out[FC_PARAM_STORE_BYTES - 1u] = (uint8_t)(crc >> 8);
}

int fc_params_deserialize(fc_params_t *p, const uint8_t in[FC_PARAM_STORE_BYTES]) {
  fc_params_defaults(p);
  uint16_t magic = (uint16_t)(in[0] | (in[1] << 8));
  uint16_t n = (uint16_t)(in[2] | (in[3] << 8));
  uint16_t crc = (uint16_t)(in[FC_PARAM_STORE_BYTES - 2u] | (in[FC_PARAM_STORE_BYTES - 1u] << 8));
  if (magic != FC_PARAM_STORE_MAGIC || n != FC_PARAM_COUNT ||
      crc != fc_crc16_x25(in, FC_PARAM_STORE_BYTES - 2u)) {
    return -1;
  }
  for (int i = 0; i < FC_PARAM_COUNT; i++) {
    float v;
    memcpy(&v, &in[4 + 4 * i], 4);
    if (valid_value(i, v)) p->value[i] = v;
  }
  return 0;
}

float fc_param_value(const fc_params_t *p, uint8_t index) { return p->value[index]; }
