/* Parameter table: ranges, names, refusals, persistence blob. */
#include <string.h>

#include "check.h"
#include "fc.h"

int main(void) {
  fc_params_t p;
  fc_params_defaults(&p);
  char names[FC_PARAM_COUNT][17];
  for (int i = 0; i < FC_PARAM_COUNT; i++) {
    fc_params_name(i, names[i]);
    CHECK(strlen(names[i]) > 0 && strlen(names[i]) <= 16);
    CHECK(p.value[i] >= fc_params_min(i) && p.value[i] <= fc_params_max(i));
    CHECK(fc_params_find(names[i]) == i);
    for (int j = 0; j < i; j++) CHECK(strcmp(names[i], names[j]) != 0);
  }
  CHECK(fc_params_find("NO_SUCH_PARAM") == -1);
  int k = fc_params_find("POS_KP");
  CHECK(fc_params_set(&p, k, 2.0f) == 0 && p.value[k] == 2.0f);
  CHECK(fc_params_set(&p, k, 1e6f) == -2 && p.value[k] == 2.0f);
  CHECK(fc_params_set(&p, k, NAN) == -2);
  CHECK(fc_params_set(&p, k, INFINITY) == -2);
  CHECK(fc_params_set(&p, -1, 1.0f) == -1 && fc_params_set(&p, FC_PARAM_COUNT, 1.0f) == -1);
  int c = fc_params_find("ATT_CTRL");
  CHECK(fc_params_type(c) == FC_PT_INT);
  CHECK(fc_params_set(&p, c, 1.5f) == -2 && fc_params_set(&p, c, 2.0f) == 0);

  uint8_t blob[FC_PARAM_STORE_BYTES];
  fc_params_serialize(&p, blob);
  for (uint16_t i = 0; i < FC_PARAM_STORE_BYTES; i++) CHECK(fc_params_blob_byte(&p, i) == blob[i]);
  fc_params_t q;
  CHECK(fc_params_deserialize(&q, blob) == 0);
  CHECK(memcmp(&p, &q, sizeof(p)) == 0);
  blob[10] ^= 0x40; /* a flipped bit: the CRC refuses the whole blob */
  CHECK(fc_params_deserialize(&q, blob) == -1);
  fc_params_t d;
  fc_params_defaults(&d);
  CHECK(memcmp(&q, &d, sizeof(d)) == 0);
  /* a blob from a table with another parameter count is refused too */
  fc_params_serialize(&p, blob);
  blob[2] ^= 1;
  CHECK(fc_params_deserialize(&q, blob) == -1);
  return check_report("test_params");
}
