"""What a rotor-fault detector says, and how that goes on the wire (VEG_FDI_STATUS)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any


class FdiState(IntEnum):
    """VEG_FDI_STATE of the project dialect."""

    NOMINAL = 0
    SUSPECT = 1
    CONFIRMED = 2
    DEGRADED = 3


class FdiDetectorKind(IntEnum):
    """VEG_FDI_DETECTOR of the project dialect."""

    MODEL = 0
    THRESHOLD = 1


@dataclass(frozen=True)
class FaultReport:
    """One confirmed rotor fault."""

    t_us: int  # FC time of the sample that confirmed it
    motor: int  # 0-based, the firmware's order
    thrust_loss: float  # 0 healthy .. 1 total loss (NaN when the channel cannot tell)
    channel: str  # "dynamics", "esc" or a baseline rule
    confidence: float  # 0..1
    detection_delay_s: float  # first suspect sample -> confirmation

    def describe(self) -> str:
        """One line for a log or a STATUSTEXT (<= 50 characters). Rotors are numbered 0-3 as
        everywhere in Veg (the mixer's order; PX4's motors 1-4)."""
        loss = "" if math.isnan(self.thrust_loss) else f" {self.thrust_loss:.0%} loss"
        return f"FDI: rotor {self.motor} fault{loss} ({self.channel})"[:50]


@dataclass
class FdiStatus:
    """The detector's view after the latest sample."""

    t_us: int = 0
    state: FdiState = FdiState.NOMINAL
    detector: FdiDetectorKind = FdiDetectorKind.MODEL
    motor: int = -1
    thrust_loss: float = math.nan
    residuals: list[float] = field(default_factory=lambda: [0.0] * 4)
    test_statistic: float = 0.0
    threshold: float = math.nan
    confidence: float = 0.0
    detection_delay_s: float = math.nan
    degraded_reason: str = ""

    def to_mavlink(self, mav: Any) -> Any:
        """The VEG_FDI_STATUS message (``mav``: the generated dialect module)."""
        return mav.MAVLink_veg_fdi_status_message(
            self.t_us, int(self.state), int(self.detector), self.motor,
            float(self.thrust_loss), [float(r) for r in self.residuals],
            float(self.test_statistic), float(self.threshold), float(self.confidence),
            float(self.detection_delay_s))
