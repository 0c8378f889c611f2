"""What the experiments share: the definition record, unit helpers, standard set-up steps.

An experiment is a plain record of functions (plan, validate, analyze) and
data (name, summary, parameters, view panels), exposed as `EXPERIMENT` in its
module and registered under the `rig.experiments` entry points.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rig.config import StandConfig
from rig.params import ParameterSet
from rig.preview import Violation
from rig.sequence import Plan
from rig.units import conversion_factor

LBF_N = conversion_factor("lbf", "N")
#: The fastest command frequency a plan may ask: a tenth of the stand's 1 kHz control rate.
MAX_COMMAND_HZ = 100.0
IN_M = conversion_factor("in", "m")
#: Bridge channels zeroed and shunt-calibrated before a run puts load on the stand.
BRIDGE_CHANNELS = (
    "thrust_rod",
    "thrust_bearing",
    "torque_arm_1",
    "torque_arm_2",
    "side_load",
    "shaft_torque",
)
#: Channels nulled with the stand unloaded (the bridges and the transverse LVDT).
ZEROED_CHANNELS = (*BRIDGE_CHANNELS, "transverse_deflection")

Panels = Sequence[tuple[str, Sequence[str]]]


def no_violations(params: ParameterSet, stand: StandConfig) -> list[Violation]:
    """The default experiment-specific check: nothing beyond the generic step checks."""
    return []


@dataclass(frozen=True)
class ExperimentDefinition:
    """One experiment: its parameters, plan, checks, analysis and live-view panels."""

    name: str
    summary: str
    parameters: tuple[Any, ...]
    build_plan: Callable[[ParameterSet, StandConfig], Plan]
    analysis: Callable[[Path, ParameterSet, StandConfig], dict[str, Any]]
    checks: Callable[[ParameterSet, StandConfig], list[Violation]] = no_violations
    view: Panels = field(default_factory=tuple)
    #: The results `rig run` prints under the verdict: (label, key, unit), a nested key
    #: dotted ("wear_trend.nut_torque.growth"), and a factor after the unit where the
    #: result is shown scaled (a fraction as %: `("growth", "…growth", "%", 100.0)`).
    headline: tuple[tuple[str, str, str] | tuple[str, str, str, float], ...] = ()

    def plan(self, params: ParameterSet, stand: StandConfig) -> Plan:
        """Expand the parameters into the plan."""
        return self.build_plan(params, stand)

    def validate(self, params: ParameterSet, stand: StandConfig) -> list[Violation]:
        """Experiment-specific reasons to refuse."""
        return self.checks(params, stand)

    def analyze(self, log_path: Path, params: ParameterSet, stand: StandConfig) -> dict[str, Any]:
        """Results from the run's own log."""
        return self.analysis(log_path, params, stand)

    def panels(self) -> Panels:
        """The live view's panels."""
        return self.view


def nut_to_screw_rad(distance_m: float, stand: StandConfig) -> float:
    """Screw rotation that moves the nut `distance_m`."""
    return distance_m * 2 * math.pi / stand.screw.lead_m


def screw_rad_to_nut_m(angle_rad: float, stand: StandConfig) -> float:
    """Nut travel for a screw rotation."""
    return angle_rad * stand.screw.lead_m / (2 * math.pi)


def kip(force_n: float) -> float:
    """Newtons in kip, for messages."""
    return force_n / LBF_N / 1000.0


#: Panels most experiments share: the load loop, forces, positions, torque, pressures.
STANDARD_PANELS: Panels = (
    ("Force: command vs feedback", ("control/force_command", "control/force_feedback")),
    ("Forces", ("channels/thrust_rod", "channels/thrust_bearing", "channels/side_load")),
    ("Nut position", ("channels/axial_position",)),
    ("Screw angle", ("channels/screw_angle",)),
    ("Torque", ("channels/shaft_torque", "channels/motor_torque")),
    ("Torque-arm forces", ("channels/torque_arm_1", "channels/torque_arm_2")),
    ("Pressures", ("channels/pressure_supply", "channels/pressure_cap", "channels/pressure_rod")),
    ("Valve", ("control/valve_command", "channels/valve_current")),
)
