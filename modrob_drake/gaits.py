"""Preset gaits that actually move each formation (report §1), and their headings.

With isotropic friction lateral undulation does not go (SPEC §1), so the
snake sidewinds; the caterpillar runs a vertical travelling wave; the
quadruped trots. Each preset comes with the heading (yaw about the world z
axis) that turns its direction of travel onto the world +x axis, along which
terrain courses are laid out. The same gaits are in ``systems/*_flat.yaml``
(a test keeps them equal).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .scenario import IjspeertCpg


@dataclass(frozen=True)
class GaitPreset:
    """A gait and the yaw [deg] that sends the formation along world +x."""

    controller: IjspeertCpg
    heading_yaw_deg: float
    description: str


def _sidewinding(n: int) -> IjspeertCpg:
    # Yaw joints (even) lead the pitch joints (odd) by 90°; 0.6 rad lag per pair.
    amp, psi = [], []
    for j in range(n):
        k = j // 2
        if j % 2 == 0:
            amp.append(0.6)
            psi.append(round(-0.6 * k, 4) + 0.0)
        else:
            amp.append(0.3)
            psi.append(round(math.pi / 2 - 0.6 * k, 4))
    return IjspeertCpg(frequency=1.0, amplitude=amp, offset=[0.0], phase_offsets=psi)


def preset_gait(formation: str) -> GaitPreset:
    """The preset gait of a formation preset name (``caterpillar-<n>``, ``snake-<n>``, ``quadruped``)."""
    m = re.fullmatch(r"(caterpillar|snake|manipulator)-(\d+)", formation)
    if formation == "quadruped":
        return GaitPreset(
            IjspeertCpg(frequency=0.8, amplitude=[0.0] + [0.5, 0.3] * 4,
                        offset=[0.0] + [0.0, 0.6] * 4,
                        phase_offsets=[0.0, 3.1416, 1.5708, 3.1416, -1.5708, 0.0, -1.5708,
                                       0.0, 1.5708]),
            180.0, "trot: diagonal legs in phase; walks towards the core module's -x")
    if m and m.group(1) == "caterpillar":
        return GaitPreset(IjspeertCpg(frequency=1.0, amplitude=[0.5], offset=[0.0],
                                      phase_lag=1.0),
                          0.0, "vertical travelling wave, 1 Hz, lag 1 rad")
    if m and m.group(1) == "snake":
        return GaitPreset(_sidewinding(int(m.group(2))), 90.0,
                          "sidewinding: moves towards the body's -y")
    if m and m.group(1) == "manipulator":
        n = int(m.group(2))
        return GaitPreset(IjspeertCpg(frequency=0.5, amplitude=[0.4] * n, offset=[0.0],
                                      phase_lag=1.0), 0.0, "waving (a fixed base does not travel)")
    raise ValueError(f"no preset gait for formation {formation!r}")
