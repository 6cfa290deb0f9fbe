/*
 * simavr harness: load the bench ELF and count CPU cycles of each fc_step. The bench writes
 * GPIOR0 = 1 at the start of a step, the core writes 2, 3, 4 at its phase boundaries
 * (FC_PROFILE_MARK) and the bench writes 0 at the end; GPIOR1 names the phase/controller
 * group, GPIOR2 = 0xAA ends the run. Prints one line per group, the mean cycles of each
 * segment in flight, and a JSON summary line.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_ioport.h"
#include "sim_avr.h"
#include "sim_elf.h"

#define N_SEG 5
static const char *const SEG_NAMES[N_SEG] = {"", "estimator", "modes+control", "mixer+observer",
                                             "telemetry"};
static avr_cycle_count_t t_start, t_mark;
static uint8_t group, last_mark;
static uint64_t sum[256], n[256], mx[256], seg[N_SEG], seg_steps;
static int done;

static void on_gpior0(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)param;
  avr->data[addr] = v;
  if (t_start && last_mark < N_SEG && (group & 0x20)) seg[last_mark] += avr->cycle - t_mark;
  t_mark = avr->cycle;
  last_mark = v;
  if (v == 1) {
    t_start = avr->cycle;
  } else if (v == 0 && t_start) {
    uint64_t c = avr->cycle - t_start;
    sum[group] += c;
    n[group]++;
    if (c > mx[group]) mx[group] = c;
    if (group & 0x20) seg_steps++;
    t_start = 0;
  }
}

static void on_gpior1(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)param;
  avr->data[addr] = v;
  group = v;
}

static void on_gpior2(struct avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param) {
  (void)param;
  avr->data[addr] = v;
  if (v == 0xAA) done = 1;
}

int main(int argc, char **argv) {
  if (argc < 3) {
    fprintf(stderr, "usage: %s FIRMWARE.elf MCU\n", argv[0]);
    return 2;
  }
  elf_firmware_t fw;
  memset(&fw, 0, sizeof(fw));
  if (elf_read_firmware(argv[1], &fw) != 0) {
    fprintf(stderr, "cannot read %s\n", argv[1]);
    return 2;
  }
  avr_t *avr = avr_make_mcu_by_name(argv[2]);
  if (!avr) {
    fprintf(stderr, "simavr does not know %s\n", argv[2]);
    return 2;
  }
  avr_init(avr);
  avr->frequency = 16000000;
  avr_load_firmware(avr, &fw);
  /* GPIOR0, GPIOR1, GPIOR2: I/O 0x1E, 0x2A, 0x2B = data space 0x3E, 0x4A, 0x4B */
  avr_register_io_write(avr, 0x3E, on_gpior0, NULL);
  avr_register_io_write(avr, 0x4A, on_gpior1, NULL);
  avr_register_io_write(avr, 0x4B, on_gpior2, NULL);
  for (long i = 0; i < 2000000000L && !done; i++) {
    int state = avr_run(avr);
    if (state == cpu_Done || state == cpu_Crashed) break;
  }
  if (!done) {
    fprintf(stderr, "bench firmware did not finish\n");
    return 1;
  }
  uint64_t worst = 0, flight_sum = 0, flight_n = 0;
  for (int g = 0; g < 256; g++) {
    if (!n[g]) continue;
    printf("cycles %s %s %llu %.0f %llu\n", (g & 0x20) ? "flight" : "ground",
           (g & 3) == 0 ? "lqr" : ((g & 3) == 1 ? "pid" : "fbl_pd"), (unsigned long long)n[g],
           (double)sum[g] / (double)n[g], (unsigned long long)mx[g]);
    if (mx[g] > worst) worst = mx[g];
    if (g & 0x20) {
      flight_sum += sum[g];
      flight_n += n[g];
    }
  }
  for (int k = 1; k < N_SEG; k++)
    printf("segment %s %.0f\n", SEG_NAMES[k],
           seg_steps ? (double)seg[k] / (double)seg_steps : 0.0);
  printf("{\"cycles_per_step_max\": %llu, \"cycles_per_step_flight_mean\": %.0f, \"mcu\": \"%s\"}\n",
         (unsigned long long)worst, flight_n ? (double)flight_sum / (double)flight_n : 0.0, argv[2]);
  return 0;
}
