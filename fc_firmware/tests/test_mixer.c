/* Mixer: allocation signs, saturation priority, motor-loss mixing. */
#include <string.h>

#include "check.h"
#include "fc.h"

static fc_state_t st;

static void mixed(float thrust, float tx, float ty, float tz) {
  st.thrust_sp_n = thrust;
  st.torque_cmd[0] = tx;
  st.torque_cmd[1] = ty;
  st.torque_cmd[2] = tz;
  fc_mix(&st);
}

int main(void) {
  fc_init(&st, NULL);
  st.armed = 1;
  st.mode = FC_MODE_HOLD;
  const float hover = FC_AF_MASS_KG * FC_AF_GRAVITY_M_S2;

  /* hover: four equal thrusts summing to the weight, no torque */
  mixed(hover, 0, 0, 0);
  for (int i = 0; i < 4; i++) CHECK_NEAR(st.motor_thrust_n[i], hover / 4, 1e-4);
  CHECK(!st.mixer_saturated);
  /* u = sqrt(T / T_max): hover thrust per rotor */
  CHECK_NEAR(st.motor_u[0], sqrtf(hover / 4 / FC_AF_T_MAX_N), 1e-4);

  /* +roll (right side down) needs the left rotors (1 rear-left, 2 front-left) to push more */
  mixed(hover, 0.1f, 0, 0);
  CHECK(st.motor_thrust_n[1] > st.motor_thrust_n[0] && st.motor_thrust_n[2] > st.motor_thrust_n[3]);
  CHECK_NEAR(st.torque_out[0], 0.1, 1e-4);
  /* +pitch (nose up): front rotors 0 and 2 push more */
  mixed(hover, 0, 0.1f, 0);
  CHECK(st.motor_thrust_n[0] > st.motor_thrust_n[1] && st.motor_thrust_n[2] > st.motor_thrust_n[3]);
  /* +yaw: the CCW rotors 0 and 1 spin faster (their drag torque yaws the body clockwise) */
  mixed(hover, 0, 0, 0.02f);
  CHECK(st.motor_thrust_n[0] > st.motor_thrust_n[2] && st.motor_thrust_n[1] > st.motor_thrust_n[3]);
  CHECK_NEAR(st.torque_out[2], 0.02, 1e-4);

  /* saturation: full collective and a roll demand -> roll is kept, collective gives way */
  mixed(4 * FC_AF_T_MAX_N, 0.3f, 0, 0);
  CHECK(st.mixer_saturated);
  CHECK_NEAR(st.torque_out[0], 0.3, 1e-3);
  for (int i = 0; i < 4; i++) CHECK(st.motor_thrust_n[i] <= FC_AF_T_MAX_N + 1e-6f);
  /* roll and yaw together beyond the range: roll kept, yaw reduced */
  mixed(hover, 0.6f, 0, 0.2f);
  CHECK_NEAR(st.torque_out[0], 0.6, 1e-3);
  CHECK(st.torque_out[2] < 0.2f);
  /* an impossible roll demand is scaled, never produces thrust outside [0, T_max] */
  mixed(hover, 50.0f, -50.0f, 5.0f);
  for (int i = 0; i < 4; i++)
    CHECK(st.motor_thrust_n[i] >= 0.0f && st.motor_thrust_n[i] <= FC_AF_T_MAX_N + 1e-6f);
  CHECK(st.torque_out[0] > 0.0f && st.torque_out[1] < 0.0f);

  /* motor loss: the lost rotor is 0, collective and roll/pitch come from the other three */
  st.mode = FC_MODE_MOTOR_LOSS;
  st.lost_motor = 0;
  mixed(0.8f * hover, 0.0f, 0.0f, 0.3f);
  CHECK(st.motor_thrust_n[0] == 0.0f && st.motor_u[0] == 0.0f);
  float sum = 0;
  for (int i = 0; i < 4; i++) sum += st.motor_thrust_n[i];
  CHECK_NEAR(sum, 0.8f * hover, 1e-3);
  CHECK_NEAR(st.torque_out[0], 0.0, 1e-3);
  CHECK_NEAR(st.torque_out[1], 0.0, 1e-3);
  /* yaw is whatever three rotors give: not the 0.3 asked */
  CHECK(fabsf(st.torque_out[2] - 0.3f) > 0.1f);

  /* ground contact (touchdown evidence held FC_GROUND_CONTACT_STEPS, and for
   * FC_GROUND_CONTACT_HOLD_STEPS after it: fc_modes.c): a low thrust asked with
   * a large roll/pitch demand is not raised to make room for the torque; the torque gives way
   * (in the air the collective is raised instead, the demand kept) */
  st.mode = FC_MODE_MOTOR_LOSS;
  st.lost_motor = 3;
  st.contact_hold = 0;
  mixed(0.2f * hover, 0.0f, 0.25f, 0.0f);
  float air_sum = 0;
  for (int i = 0; i < 4; i++) air_sum += st.motor_thrust_n[i];
  CHECK(air_sum > 0.3f * hover); /* raised for the torque */
  st.contact_hold = FC_GROUND_CONTACT_HOLD_STEPS;
  mixed(0.2f * hover, 0.0f, 0.25f, 0.0f);
  float ground_sum = 0;
  for (int i = 0; i < 4; i++) {
    ground_sum += st.motor_thrust_n[i];
    CHECK(st.motor_thrust_n[i] >= 0.0f);
  }
  CHECK(ground_sum <= 0.2f * hover + 1e-3f);
  CHECK(st.mixer_saturated);
  st.mode = FC_MODE_HOLD; /* four rotors, same rule */
  st.lost_motor = -1;
  mixed(0.1f * hover, 0.4f, 0.0f, 0.0f);
  ground_sum = 0;
  for (int i = 0; i < 4; i++) ground_sum += st.motor_thrust_n[i];
  CHECK_NEAR(ground_sum, 0.1f * hover, 1e-3);
  CHECK(st.torque_out[0] > 0.0f && st.torque_out[0] < 0.4f);
  st.contact_hold = 0;

  /* idle when armed with no thrust asked */
  st.mode = FC_MODE_HOLD;
  st.lost_motor = -1;
  mixed(0, 0, 0, 0);
  for (int i = 0; i < 4; i++) CHECK(st.motor_u[i] > 0.05f && st.motor_u[i] < 0.1f);
  return check_report("test_mixer");
}
