"""Render the firmware's parameter table (the X-macro in fc_params.h) as Markdown.

ArduPilot style: parameters are documented where they are declared, and the README table
is generated from that one place; a test keeps the README in step.
"""

from __future__ import annotations

import re
from pathlib import Path

PARAMS_H = Path(__file__).resolve().parents[2] / "fc_firmware" / "core" / "fc_params.h"
README = Path(__file__).resolve().parents[2] / "README.md"
BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"

_ROW = re.compile(
    r'X\((?P<name>\w+), FC_PT_(?P<type>\w+), (?P<default>[^,]+), (?P<lo>[^,]+), (?P<hi>[^,]+), '
    r'"(?P<unit>[^"]*)", "(?P<desc>[^"]*)"\)'
)


def _num(text: str) -> str:
    text = text.strip()
    if text.startswith("FC_AF_"):
        return f"airframe ({text})"
    return text.rstrip("f") if re.match(r"^-?[\d.]+f?$", text) else text


def parameter_rows() -> list[dict[str, str]]:
    """One dict per parameter, in table order."""
    return [m.groupdict() for m in _ROW.finditer(PARAMS_H.read_text())]


def render_markdown() -> str:
    """The Markdown table (without the README markers)."""
    lines = ["| name | type | default | min | max | unit | description |",
             "|---|---|---|---|---|---|---|"]
    for r in parameter_rows():
        lines.append(
            f"| `{r['name']}` | {r['type'].lower()} | {_num(r['default'])} | {_num(r['lo'])} | "
            f"{_num(r['hi'])} | {r['unit']} | {r['desc']} |"
        )
    return "\n".join(lines)


def readme_is_current(readme: Path = README) -> bool:
    """True when the README's table between the markers equals :func:`render_markdown`."""
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        return False
    body = text.split(BEGIN, 1)[1].split(END, 1)[0].strip()
    return body == render_markdown()


def update_readme(readme: Path = README) -> None:
    """Rewrite the table between the markers."""
    text = readme.read_text()
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(f"{head}{BEGIN}\n{render_markdown()}\n{END}{tail}")
