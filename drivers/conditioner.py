"""Signal-conditioner racks on a serial line: a line-based ASCII protocol with CRC-8 checksums.

One request, one reply, each a line:

    request:  $<body>*<crc>\\r\\n          body = COMMAND [ARG ...]
    reply:    $OK <request body>[ <result>...]*<crc>\\r\\n
              $ERR <code> <message>*<crc>\\r\\n

`crc` is two upper-case hex digits, the CRC-8 (polynomial 0x07, initial 0,
no reflection, no final XOR) of the body's bytes. A reply repeats the
request's body so it cannot be mistaken for the answer to another request.

| request | result fields |
|---|---|
| `ID` | `<slots> <firmware> <model...>` |
| `GAIN <slot>` | `<gain>` |
| `EXC <slot>` | `<excitation volts>` |
| `SHUNT <slot> ON` / `OFF` | none |
| `ZERO <slot>` | `<offset removed, volts>` |
| `STAT <slot>` | `bridge=ok|open shunt=on|off zero=<volts>` |

Error codes: E1 checksum mismatch (the request arrived damaged: retried), E2
unknown command, E3 bad argument, E4 bridge open, E5 framing.

The driver retries a request whose reply is missing or damaged (a timeout, no
`$`, a bad CRC, a reply to a different request) `retries` times, then raises:
`DeviceSilentError` if nothing ever came back, `DeviceProtocolError` if only
damaged replies did. An `$ERR` other than E1 is an answer and raises
`ConditionerCommandError` at once.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from drivers.errors import (
    ConditionerCommandError,
    DeviceProtocolError,
    DeviceSilentError,
    ParameterError,
)
from drivers.sensors import ShuntCalResult, evaluate_shunt_calibration
from drivers.transports.serial_line import SerialLine, read_line

CHECKSUM_RETRY_CODE = "E1"
_MAX_LINE_BYTES = 256


def crc8(data: bytes) -> int:
    """CRC-8, polynomial x^8 + x^2 + x + 1 (0x07), initial value 0, MSB first."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc << 1) ^ 0x07 if crc & 0x80 else crc << 1
        crc &= 0xFF
    return crc


def frame(body: str) -> bytes:
    """The line carrying `body`: `$body*CC\\r\\n`."""
    raw = body.encode("ascii")
    return b"$" + raw + b"*" + f"{crc8(raw):02X}".encode("ascii") + b"\r\n"


def unframe(line: bytes) -> str | None:
    """The body of a well-formed line, or None if it is damaged."""
    line = line.rstrip(b"\r\n")
    if len(line) < 4 or not line.startswith(b"$") or line[-3:-2] != b"*":
        return None
    body, check = line[1:-3], line[-2:]
    try:
        if int(check, 16) != crc8(body):
            return None
        return body.decode("ascii")
    except ValueError:
        return None


@dataclass(frozen=True)
class ConditionerParams:
    """The rack's slot count and how patient the driver is: read timeout per attempt, retries."""

    slots: int
    timeout_s: float = 0.2
    retries: int = 2


@dataclass(frozen=True)
class ConditionerIdentity:
    """What `ID` reports."""

    model: str
    firmware: str
    slots: int


@dataclass(frozen=True)
class SlotStatus:
    """What `STAT` reports for one slot."""

    slot: int
    bridge_ok: bool
    shunt_engaged: bool
    zero_offset_v: float


class ConditionerDriver:
    """Requests to one conditioner rack over a `SerialLine` (a pyserial port)."""

    def __init__(
        self, line: SerialLine, params: ConditionerParams, name: str = "conditioner"
    ) -> None:
        if params.slots < 1:
            raise ParameterError("slots", f"expected at least one slot, got {params.slots}")
        if params.retries < 0:
            raise ParameterError("retries", f"expected 0 or more retries, got {params.retries}")
        self.line = line
        self.params = params
        self.name = name
        line.timeout = params.timeout_s
        # the status poll and a zero or shunt check may ask from two threads at once
        self._exchange = threading.Lock()

    def identify(self) -> ConditionerIdentity:
        """Model, firmware and slot count of the rack."""
        fields = self._request("ID", 3)
        slots, firmware, model = fields[0], fields[1], " ".join(fields[2:])
        return ConditionerIdentity(model, firmware, round(self._float(slots, "slot count")))

    def read_gain(self, slot: int) -> float:
        """The slot's amplifier gain."""
        return self._float(self._request(f"GAIN {self._slot(slot)}", 1)[0], "gain")

    def read_excitation_v(self, slot: int) -> float:
        """The slot's bridge excitation, volts."""
        return self._float(self._request(f"EXC {self._slot(slot)}", 1)[0], "excitation")

    def set_shunt(self, slot: int, engaged: bool) -> None:
        """Switch the slot's shunt-calibration resistor in or out."""
        self._request(f"SHUNT {self._slot(slot)} {'ON' if engaged else 'OFF'}", 0)

    def auto_zero(self, slot: int) -> float:
        """Null the slot's output at the present load; returns the offset removed, volts."""
        return self._float(self._request(f"ZERO {self._slot(slot)}", 1)[0], "zero offset")

    def status(self, slot: int) -> SlotStatus:
        """Bridge continuity, shunt relay and zero offset of a slot."""
        fields = self._request(f"STAT {self._slot(slot)}", 3)
        values = dict(field.partition("=")[::2] for field in fields)
        try:
            bridge, shunt, zero = values["bridge"], values["shunt"], values["zero"]
        except KeyError:
            raise DeviceProtocolError(
                self.name, f"STAT reply lacks a field: {' '.join(fields)}"
            ) from None
        return SlotStatus(slot, bridge == "ok", shunt == "on", self._float(zero, "zero offset"))

    def shunt_calibration(
        self,
        slot: int,
        channel: str,
        measure_v: Callable[[], float],
        expected_change_v: float,
        tolerance: float = 0.02,
    ) -> ShuntCalResult:
        """Shunt-calibrate one slot: read, shunt in, read, shunt out (always), compare.

        `measure_v` returns the channel's conditioner output volts as the DAQ
        sees it (an average over a short block); the stand must be unloaded.
        """
        status = self.status(slot)
        baseline = measure_v()
        self.set_shunt(slot, True)
        try:
            shunted = measure_v()
        finally:
            self.set_shunt(slot, False)
        note = "" if status.bridge_ok else "conditioner reports the bridge open"
        return evaluate_shunt_calibration(
            channel, baseline, shunted, expected_change_v, tolerance, note
        )

    # --- the exchange ----------------------------------------------------------------

    def _request(self, body: str, result_fields: int) -> list[str]:
        """Send `body`, return the result fields of its `$OK` reply (at least `result_fields`).

        One request and its reply at a time: another thread's request waits
        rather than taking this one's reply off the line.
        """
        with self._exchange:
            return self._exchange_once(body, result_fields)

    def _exchange_once(self, body: str, result_fields: int) -> list[str]:
        damaged: list[str] = []
        for _ in range(self.params.retries + 1):
            self.line.reset_input_buffer()
            self.line.write(frame(body))
            raw = read_line(self.line, _MAX_LINE_BYTES)
            if not raw:
                continue
            reply = unframe(raw)
            if reply is None:
                damaged.append(repr(raw[:40]))
                continue
            if reply.startswith("ERR "):
                code, _, message = reply[4:].partition(" ")
                if code == CHECKSUM_RETRY_CODE:
                    damaged.append(f"device saw a damaged request ({message})")
                    continue
                raise ConditionerCommandError(
                    self.name, f"{body!r} refused: {code} {message}", code
                )
            prefix = f"OK {body}"
            if reply != prefix and not reply.startswith(prefix + " "):
                damaged.append(f"reply {reply!r} answers another request")
                continue
            fields = reply[len(prefix) :].split()
            if len(fields) < result_fields:
                raise DeviceProtocolError(
                    self.name, f"reply {reply!r} to {body!r} is missing fields"
                )
            return fields
        attempts = self.params.retries + 1
        if damaged:
            raise DeviceProtocolError(
                self.name,
                f"{body!r}: only damaged replies in {attempts} attempts (last: {damaged[-1]})",
            )
        raise DeviceSilentError(
            self.name, f"{body!r}: no reply in {attempts} attempts of {self.params.timeout_s:g} s"
        )

    def _slot(self, slot: int) -> int:
        if not 0 <= slot < self.params.slots:
            raise ParameterError(
                "slot", f"the rack has slots 0..{self.params.slots - 1}, got {slot}"
            )
        return slot

    def _float(self, text: str, what: str) -> float:
        try:
            return float(text)
        except ValueError:
            raise DeviceProtocolError(self.name, f"{what} {text!r} is not a number") from None
