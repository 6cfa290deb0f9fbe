/* Touchdown evidence and ground contact: the hysteresis the mixer's ground-contact rule
 * reads (fc_modes.c). */
#include "check.h"
#include "fc.h"

static fc_state_t st;

static void steps(int n, uint8_t descending, uint8_t evidence) {
  for (int i = 0; i < n; i++) fc_touchdown_evidence(&st, descending, evidence);
}

int main(void) {
  fc_init(&st, NULL);
  /* evidence shorter than FC_GROUND_CONTACT_STEPS is not ground contact */
  steps(FC_GROUND_CONTACT_STEPS - 1, 1, 1);
  CHECK(st.contact_hold == 0);
  steps(1, 1, 1);
  CHECK(st.contact_hold > 0);
  CHECK(st.landed_steps == FC_GROUND_CONTACT_STEPS);
  /* a bounce: evidence lost for 5 steps, then back. Ground contact holds through it (the
   * mixer keeps the collective down), while the disarm count starts again */
  steps(5, 1, 0);
  CHECK(st.contact_hold > 0);
  CHECK(st.landed_steps == 0);
  steps(2, 1, 1);
  CHECK(st.contact_hold > 0);
  /* bouncing as in the VIO fault demo (evidence 25 steps, lost 4, for 3 s): held throughout */
  uint8_t held = 1;
  for (int cycle = 0; cycle < 10; cycle++) {
    steps(4, 1, 0);
    held = held && st.contact_hold > 0;
    steps(25, 1, 1);
    held = held && st.contact_hold > 0;
  }
  CHECK(held);
  /* in the air again: evidence gone for FC_GROUND_CONTACT_HOLD_STEPS ends it */
  steps(FC_GROUND_CONTACT_HOLD_STEPS - 1, 1, 0);
  CHECK(st.contact_hold > 0);
  steps(1, 1, 0);
  CHECK(st.contact_hold == 0);
  /* outside LAND / motor loss there is no ground contact, whatever the evidence said */
  steps(FC_GROUND_CONTACT_STEPS, 1, 1);
  CHECK(st.contact_hold > 0);
  steps(1, 0, 0);
  CHECK(st.contact_hold == 0);
  return check_report("test_landing");
}
