#!/usr/bin/env python3
"""Check an AVR ELF against flash and static-RAM limits (used by `make size`).

flash = .text + .data (initialised data is stored in flash too); static RAM = .data + .bss
+ .noinit. Exits 1, naming the section totals, when either limit is exceeded.
"""

import re
import subprocess
import sys


def sizes(elf: str) -> dict[str, int]:
    out = subprocess.run(["avr-size", "-A", elf], capture_output=True, text=True, check=True).stdout
    return {m.group(1): int(m.group(2)) for m in re.finditer(r"^(\.\w+)\s+(\d+)", out, re.M)}


def main() -> int:
    elf, flash_limit, ram_limit = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    s = sizes(elf)
    flash = s.get(".text", 0) + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
    print(f"flash_bytes {flash} (limit {flash_limit})  static_ram_bytes {ram} (limit {ram_limit})")
    bad = []
    if flash > flash_limit:
        bad.append(f"flash {flash} B > {flash_limit} B")
    if ram > ram_limit:
        bad.append(f"static RAM {ram} B > {ram_limit} B")
    if bad:
        print("size check FAILED: " + "; ".join(bad), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
