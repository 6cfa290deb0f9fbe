"""The demo's live terminal view (rich): mode, position, battery, planner, FDI, vision and
link counters, with a progress bar over the mission items; redrawn a few times a second of
wall time. On a terminal only: into a pipe or a log the demo prints its event lines alone."""

from __future__ import annotations

import time
from typing import Any

from rich.console import Console, Group
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table


class LiveView:
    """A lockstep tick hook that redraws the status table (see the module docstring)."""

    def __init__(self, console: Console, sim, executor, navigator, fdi, camera: Any,
                 n_items: int, hz: float = 4.0, vio: Any = None) -> None:
        self.sim, self.executor, self.navigator = sim, executor, navigator
        self.fdi, self.camera, self.vio = fdi, camera, vio  # vio: a SitlVio, or None (mocap)
        self.enabled = console.is_terminal
        self.period_s = 1.0 / hz
        self._next = 0.0
        self.progress = Progress(TextColumn("mission"), BarColumn(), TextColumn(
            "{task.completed}/{task.total} items"))
        self.task = self.progress.add_task("mission", total=n_items)
        self.live = Live(self._render(), console=console, refresh_per_second=hz,
                         transient=True) if self.enabled else None

    def __enter__(self) -> LiveView:
        if self.live is not None:
            self.live.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self.live is not None:
            self.live.__exit__(*exc)

    def _render(self):
        sim, s = self.sim, self.sim.vehicle.state
        t = Table(show_header=False, box=None)
        t.add_row("sim time", f"{sim.t_s:6.1f} s")
        t.add_row("mode", f"{sim.mode()}{' (armed)' if sim.fw.debug().armed else ''}")
        t.add_row("position NED", f"{s.pos_m[0]:6.2f} {s.pos_m[1]:6.2f} {s.pos_m[2]:6.2f} m")
        t.add_row("battery", f"{sim.voltage_v:.2f} V, {sim.current_a:.1f} A")
        if self.vio is None:
            t.add_row("navigation", "mocap (VIO not in the loop)")
        else:
            c = self.vio.component
            t.add_row("navigation", f"VIO: {c.tracking}, {c.sent} estimates, "
                                    f"{c.latency_s * 1e3:.0f} ms/frame")
        t.add_row("planner", f"{self.navigator.replans} replans, "
                             f"{self.navigator.switches} path switches")
        st = self.fdi.detector.status
        t.add_row("FDI", f"{st.state.name} ({len(self.fdi.reports)} fault reports)")
        if self.camera is not None:
            t.add_row("vision", f"{self.camera.pipe.frames} frames, "
                                f"{len(self.camera.messages)} reports")
        bridge = getattr(sim, "uart_bridge", None)
        if bridge is not None:  # the router's counters: rx/tx frames per link
            t.add_row("link", "  ".join(f"{name} {st['rx_msgs']}/{st['tx_msgs']}"
                                        + (f" ({st['no_route']} no route)" if st["no_route"]
                                           else "")
                                        for name, st in bridge.stats().items())
                      + "  (rx/tx frames)")
        else:
            t.add_row("link", f"{len(sim.messages)} FC messages")
        self.progress.update(self.task, completed=len(self.executor.reached))
        return Group(t, self.progress)

    def __call__(self, sim) -> None:
        if self.live is None:
            return
        now = time.monotonic()
        if now >= self._next:
            self._next = now + self.period_s
            self.live.update(self._render())
