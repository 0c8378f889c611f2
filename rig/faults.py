"""Fault specifications for the simulated stand: `--fault KIND@T[:ARGS]`.

Trip faults must end the run with the stand safe and the cause logged;
degradation faults leave the stand safe to run and must show in the
analysis or the health monitor. `T` is simulated seconds from the start of
the run (default 0); ARGS are comma-separated.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from rig.config import StandConfig
from rig.errors import RigInputError

ArgKind = Literal["channel", "fraction", "factor", "seconds"]

#: The largest value of each kind of number a fault takes. Beyond these the
#: fault rehearses nothing: a friction factor of 10 000 already saturates the
#: stand's inputs, and a tick a second late has long overrun the DAQ's FIFO.
ARGUMENT_MAXIMUM: dict[ArgKind, float] = {"fraction": 1.0, "factor": 1000.0, "seconds": 1.0}


@dataclass(frozen=True)
class FaultKind:
    """One kind of fault: trip or degradation, its arguments and their defaults."""

    name: str
    trip: bool
    arguments: tuple[tuple[str, ArgKind], ...]
    defaults: tuple[str, ...]
    description: str


FAULT_KINDS: dict[str, FaultKind] = {
    kind.name: kind
    for kind in (
        FaultKind(
            "sensor-open",
            True,
            (("channel", "channel"),),
            ("thrust_rod",),
            "a bridge opens: output to a rail",
        ),
        FaultKind(
            "sensor-stuck",
            True,
            (("channel", "channel"),),
            ("thrust_rod",),
            "a sensor output freezes",
        ),
        FaultKind(
            "valve-stuck",
            True,
            (("spool", "fraction"),),
            ("0.3",),
            "the servo-valve spool sticks at a position",
        ),
        FaultKind("pressure-loss", True, (), (), "the supply pressure collapses"),
        FaultKind("estop", True, (), (), "someone presses an e-stop"),
        FaultKind("gate-open", True, (), (), "the fence gate opens"),
        FaultKind("drive-fault", True, (), (), "the drive goes to FAULT and sends EMCY"),
        FaultKind("can-silence", True, (), (), "the drive stops answering on the bus"),
        FaultKind("conditioner-silence", True, (), (), "a signal conditioner stops answering"),
        FaultKind("screw-jam", True, (), (), "the roller screw jams"),
        FaultKind(
            "tick-overrun",
            True,
            (("extra", "seconds"),),
            ("0.005",),
            "each tick's work takes this long: past the tick period the loop falls behind",
        ),
        FaultKind(
            "sensor-noise",
            False,
            (("channel", "channel"), ("factor", "factor")),
            ("thrust_rod", "10"),
            "a sensor's noise grows",
        ),
        FaultKind(
            "bearing-wear",
            False,
            (("factor", "factor"),),
            ("3",),
            "screw and bearing friction grow, wear accelerates",
        ),
        FaultKind(
            "flux-weakening",
            False,
            (("fraction", "fraction"),),
            ("0.7",),
            "the motor's k_m drops to a fraction",
        ),
    )
}


@dataclass(frozen=True)
class FaultSpec:
    """A fault to inject at a simulated time, with typed arguments."""

    kind: str
    time_s: float
    channel: str | None = None
    value: float | None = None

    @property
    def trip(self) -> bool:
        """True for a fault that must end the run."""
        return FAULT_KINDS[self.kind].trip

    def text(self) -> str:
        """The spec as the operator would type it."""
        arguments = [
            a for a in (self.channel, None if self.value is None else f"{self.value:g}") if a
        ]
        suffix = f":{','.join(arguments)}" if arguments else ""
        return f"{self.kind}@{self.time_s:g}{suffix}"


def parse_fault(text: str, stand: StandConfig) -> FaultSpec:
    """Parse one `KIND@T[:ARGS]`; any mistake is an input error naming it."""
    head, _, argument_text = text.partition(":")
    kind_name, at, time_text = head.partition("@")
    kind = FAULT_KINDS.get(kind_name.strip())
    if kind is None:
        raise RigInputError(
            f"--fault {text!r}: unknown fault kind {kind_name!r} (expected one of:"
            f" {', '.join(FAULT_KINDS)})"
        )
    if at and not time_text.strip():
        raise RigInputError(f"--fault {text!r}: no time after '@' (expected seconds, e.g. @5)")
    try:
        time_s = float(time_text) if at else 0.0
    except ValueError:
        raise RigInputError(
            f"--fault {text!r}: the time {time_text!r} is not a number of seconds"
        ) from None
    if not math.isfinite(time_s) or time_s < 0:
        raise RigInputError(
            f"--fault {text!r}: the time must be a finite, non-negative number of seconds"
        )
    given = [part.strip() for part in argument_text.split(",")] if argument_text else []
    if len(given) > len(kind.arguments):
        raise RigInputError(
            f"--fault {text!r}: {kind.name} takes {len(kind.arguments)} argument(s)"
            f" ({', '.join(name for name, _ in kind.arguments) or 'none'})"
        )
    values = given + list(kind.defaults[len(given) :])
    channel, number = None, None
    for (name, arg_kind), value in zip(kind.arguments, values, strict=True):
        if arg_kind == "channel":
            if value not in stand.channels:
                raise RigInputError(
                    f"--fault {text!r}: {name} {value!r} is not an analog channel of the stand"
                )
            channel = value
            continue
        try:
            number = float(value)
        except ValueError:
            raise RigInputError(f"--fault {text!r}: {name} {value!r} is not a number") from None
        if not math.isfinite(number):
            raise RigInputError(f"--fault {text!r}: {name} must be a finite number")
        maximum = ARGUMENT_MAXIMUM[arg_kind]
        if arg_kind == "fraction" and not 0 <= number <= maximum:
            raise RigInputError(f"--fault {text!r}: {name} must lie between 0 and 1")
        if arg_kind in ("factor", "seconds") and not 0 < number <= maximum:
            unit = " s" if arg_kind == "seconds" else ""
            raise RigInputError(
                f"--fault {text!r}: {name} must be positive and at most {maximum:g}{unit}"
            )
    return FaultSpec(kind.name, time_s, channel, number)


def parse_faults(texts: Sequence[str], stand: StandConfig) -> list[FaultSpec]:
    """Parse every `--fault`."""
    return [parse_fault(text, stand) for text in texts]
