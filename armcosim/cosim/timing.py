"""Step times and real-time pacing: what a run says about the 1 ms deadline of the rig.

Each participant's ``fmi2DoStep`` is timed around the call on the monotonic clock, and so is the
whole step (every FMI call of its row); a paced run also records how late each step began after
its release ``t0 + k·h/speed``. The times go to their own log channel, ``/step_time``, in
seconds, one row per step like every other channel, from the C stepper and the Python loop alike.
Wall-clock times are what they are: they differ from run to run, so no test compares them bit for
bit and the simulated channels never depend on them.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import ArmcosimError
from ..mcaplog import DO_STEP_SUFFIX as DO_STEP
from ..mcaplog import STEP_TIME_TOPIC as TOPIC
from ..mcaplog import FieldInfo, field_metadata

PACED_ROWS = 10  # rows per call of the C stepper when paced: a signal or a live view waits at most this long


class Pace(NamedTuple):
    """Real-time pacing: ``speed`` times the wall clock (1: real time, 2: twice as fast)."""

    speed: float

    def period_ns(self, step: float) -> float:
        """The wall-clock period of one step of h s at this speed, in ns."""
        return step * 1e9 / self.speed


def pace(speed: float | None) -> Pace | None:
    """The pacing for ``--realtime --speed X`` (None: as fast as the machine goes)."""
    if speed is None:
        return None
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not math.isfinite(speed) or speed <= 0:
        raise ArmcosimError(f"realtime speed = {speed!r}: must be a finite number > 0 (1 is real time, "
                            "2 twice as fast as the wall clock)")
    return Pace(float(speed))


class StepTiming:
    """The timing columns of a run's frame: per row, each participant's doStep, the whole step and
    (paced) its lateness; what a flush logs, and what the run's real-time summary is made from."""

    def __init__(self, names: list[str], rows: int, pacing: Pace | None):
        self.names = list(names)
        self.pacing = pacing
        self.fields = [f"{n}{DO_STEP}" for n in names] + ["step"] + (["lateness"] if pacing else [])
        self.step_col = len(names)
        self.late_col = len(names) + 1 if pacing else -1
        self.frame = np.zeros((rows, len(self.fields)))
        self._lateness: list[np.ndarray] = []
        self._busy: list[np.ndarray] = []

    def describe(self, writer) -> None:
        """The step-time channel's fields: each participant's doStep and the whole step, measured in s."""
        info = {f: FieldInfo("measured", "s", f"{n}.fmi2DoStep") for f, n in zip(self.fields, self.names, strict=False)}
        info["step"] = FieldInfo("measured", "s", "step")
        if self.pacing:
            info["lateness"] = FieldInfo("measured", "s", "lateness")
        writer.add_channel(TOPIC, self.fields, "armcosim/StepTime", field_metadata(info))

    def block(self, rows: int) -> np.ndarray:
        """The first ``rows`` rows, as a flush logs them (their lateness kept for the summary)."""
        block = self.frame[:rows]
        if self.pacing:
            self._lateness.append(block[:, self.late_col].copy())
            self._busy.append(block[:, self.step_col].copy())
        return block

    def realtime_summary(self, step: float, wall_seconds: float) -> dict[str, str]:
        """The log's ``realtime`` metadata: the speed asked, the steps that overran (finished after
        the next one's release), the lateness of step starts and wall time against simulated."""
        late = np.concatenate(self._lateness) if self._lateness else np.zeros(0)
        busy = np.concatenate(self._busy) if self._busy else np.zeros(0)
        period = step / self.pacing.speed
        sim = late.size * step
        overruns = int(np.count_nonzero(late + busy > period))
        q = (lambda p: f"{float(np.quantile(late, p)):.6g}") if late.size else (lambda p: "nan")
        return {"speed": f"{self.pacing.speed:g}", "period_s": f"{period:.6g}", "steps": str(late.size),
                "overruns": str(overruns), "lateness_p50_s": q(0.5), "lateness_p99_s": q(0.99),
                "lateness_max_s": f"{float(late.max()):.6g}" if late.size else "nan",
                "wall_seconds": f"{wall_seconds:.6f}", "sim_seconds": f"{sim:.6f}",
                "wall_per_sim": f"{wall_seconds / sim:.6f}" if sim else "nan"}
