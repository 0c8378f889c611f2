"""Twin of a CIO-DAS16/330 card with a CIO-SSH16 simultaneous sample & hold, as a register file.

What the card would digitise comes from an `AnalogSource` (conditioner output
volts per input). Simulated time passes only through `advance`, which the ISA
bus calls when a driver waits for data: conversions paced by the 8254 in that
interval are done and pushed into the FIFO, which overruns when nobody drains
it.

Conversion k after the pacer is enabled at time t0 happens at
t0 + (k + 1) x P, P = N1 x N2 / clock (counters 1 and 2 cascaded, modes 2 or
3). The multiplexer steps from the low to the high scan limit; with the
sample & hold fitted all inputs are frozen at the first conversion of each
scan (the hold capacitors then droop towards zero until their turn), without
it each input is sampled at its own conversion instant. Codes are 12-bit,
offset binary over the selected range, clipped at both ends; each FIFO entry
is `(code << 4) | channel`.

Register semantics are those listed in docs/devices.md; this module is an
independent rendering of them and shares no code with the driver.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numba
import numpy as np

from sim_backend.ports import AnalogSource

#: Range (low, high) volts selected by each defined gain code.
RANGES_BY_GAIN_CODE: dict[int, tuple[float, float]] = {
    0: (-5.0, 5.0),
    1: (-2.5, 2.5),
    2: (-1.25, 1.25),
    3: (-0.625, 0.625),
    4: (0.0, 10.0),
    5: (0.0, 5.0),
    6: (0.0, 2.5),
    7: (0.0, 1.25),
    8: (-10.0, 10.0),
}
UNIPOLAR_GAIN_CODES = frozenset({4, 5, 6, 7})
#: Time the A/D needs for one conversion (330 kS/s).
A_D_CONVERSION_S = 1.0 / 330_000.0
#: Droop smaller than this over a scan (a hundredth of the finest LSB) is not computed.
DROOP_RESOLUTION_V = 1.25 / 4096 / 100
BOARD_ID_BITS = 0xF0
PORT_SPAN = 20


@dataclass(frozen=True)
class _ScanPlan:
    """What encoding a scan needs, per scan position: channel, tag, SSH gain, droop, range."""

    channels: np.ndarray
    tags: np.ndarray
    gains: np.ndarray
    droop_v: np.ndarray
    codes_per_volt: float
    code_offset: float


@numba.njit(cache=True)
def _hold_and_encode(
    volts: np.ndarray,
    gains: np.ndarray,
    droop_v: np.ndarray,
    codes_per_volt: float,
    code_offset: float,
    tags: np.ndarray,
    words: np.ndarray,
) -> None:
    """Tagged 12-bit words of held scans: gain, droop towards zero, round, clip (one pass)."""
    scans, positions = volts.shape
    for scan in range(scans):
        for position in range(positions):
            value = volts[scan, position] * gains[position]
            if droop_v[position] > 0.0:
                value = math.copysign(max(abs(value) - droop_v[position], 0.0), value)
            scaled = min(max(value * codes_per_volt + code_offset, 0.0), 4095.499)
            words[scan * positions + position] = (int(scaled) << 4) | tags[position]


class _Counter8254:
    """One 8254 counter as far as the pacer needs it: mode, access mode and initial count."""

    def __init__(self) -> None:
        self.mode = 0
        self.bcd = False
        self.access = 3  # 1 LSB only, 2 MSB only, 3 LSB then MSB
        self.count = 0
        self.loaded = False
        self._partial: int | None = None
        self._read_high_next = False

    def program(self, control_word: int) -> None:
        access = (control_word >> 4) & 0x3
        if access == 0:  # counter latch command: nothing to model for a read-back of the count
            self._read_high_next = False
            return
        self.access = access
        mode = (control_word >> 1) & 0x7
        self.mode = mode & 0x3 if mode >= 6 else mode
        self.bcd = bool(control_word & 0x1)
        self.loaded = False
        self._partial = None
        self._read_high_next = False

    def write(self, value: int) -> None:
        if self.access == 1:
            self.count, self.loaded = value, True
        elif self.access == 2:
            self.count, self.loaded = value << 8, True
        elif self._partial is None:
            self._partial = value
        else:
            self.count, self.loaded = self._partial | value << 8, True
            self._partial = None

    def read(self) -> int:
        if self.access == 2 or (self.access == 3 and self._read_high_next):
            self._read_high_next = False
            return (self.count >> 8) & 0xFF
        self._read_high_next = self.access == 3
        return self.count & 0xFF

    @property
    def divisor(self) -> int | None:
        """Pulses of its input per output pulse, or None if it does not run as a rate generator."""
        if not self.loaded or self.bcd or self.mode not in (2, 3):
            return None
        divisor = self.count or 65536
        return divisor if divisor >= 2 else None


class Das16Twin:
    """The card's registers at offsets 0..19, its FIFO, pacer and sample & hold.

    `clock_hz` is the pacer-clock jumper, `mux` the 16-SE / 8-DIFF switch
    (read back in status bit 5), `ssh_gains` the CIO-SSH16 gain jumpered per
    input (None: no sample & hold fitted, every input sampled at its own
    instant), `droop_v_per_s` the hold capacitors' droop, `fifo_depth` the
    FIFO size in samples, `digital_inputs` what the 4 digital input lines read.
    """

    port_span = PORT_SPAN

    def __init__(
        self,
        source: AnalogSource,
        *,
        clock_hz: float = 10e6,
        mux: str = "single-ended",
        ssh_gains: Sequence[int] | None = (1,) * 16,
        droop_v_per_s: float = 0.0,
        fifo_depth: int = 512,
        digital_inputs: int = 0,
    ) -> None:
        self.source = source
        self.clock_hz = clock_hz
        self.sixteen_single_ended = mux == "single-ended"
        self.sample_hold = ssh_gains is not None
        gains = list(ssh_gains) if ssh_gains is not None else []
        self._input_gain = np.array((gains + [1] * 16)[:16], dtype=np.float64)
        self.droop_v_per_s = droop_v_per_s
        self.fifo_depth = fifo_depth
        self.digital_inputs = digital_inputs & 0x0F
        self.digital_outputs = 0
        self.time_s = 0.0
        self._world_time_s = 0.0
        self._low = 0
        self._high = 0
        self._gain_code = 8
        self._control = 0
        self._counter0_control = 0
        self._interrupt = False
        self._counters = [_Counter8254(), _Counter8254(), _Counter8254()]
        self._fifo = np.zeros(fifo_depth, dtype=np.uint16)
        self._held = 0
        self._overrun = False
        self._soft_start_s: float | None = None
        self._mux_channel = 0
        self._pacing = False
        self._pacer_start_s = 0.0
        self._period_s = 0.0
        self._converted = 0
        self._prepared: np.ndarray = np.zeros(0, dtype=np.uint16)
        self._prepared_first = 0
        self._plan: _ScanPlan | None = None

    # --- register access -----------------------------------------------------------

    def read_byte(self, offset: int) -> int:
        """The byte a read of BASE+offset returns."""
        if offset == 0:
            return int(self._fifo[0]) & 0xFF if self._held else 0
        if offset == 1:
            return (int(self._pop(1)[0]) >> 8) & 0xFF if self._held else 0
        if offset == 2:
            return self._low | self._high << 4
        if offset == 3:
            return BOARD_ID_BITS | self.digital_inputs
        if offset == 8:
            return self._status()
        if offset == 9:
            return self._control
        if offset == 10:
            return self._counter0_control
        if offset == 11:
            return self._gain_code
        if 12 <= offset <= 14:
            return self._counters[offset - 12].read()
        if offset in (16, 17):
            return (self._fifo_status() >> (8 * (offset - 16))) & 0xFF
        return 0xFF

    def write_byte(self, offset: int, value: int) -> None:
        """Write `value` to BASE+offset."""
        value &= 0xFF
        if offset == 0:
            self._software_trigger()
        elif offset == 2:
            self._set_scan_limits(value & 0x0F, value >> 4)
        elif offset == 3:
            self.digital_outputs = value & 0x0F
        elif offset == 8:
            self._interrupt = False
        elif offset == 9:
            self._set_control(value)
        elif offset == 10:
            self._counter0_control = value
        elif offset == 11:
            self._gain_code = value & 0x0F
            self._plan = None
        elif 12 <= offset <= 14:
            self._counters[offset - 12].write(value)
            self._restart_pacer_if_running()
        elif offset == 15:
            selected = value >> 6
            if selected < 3:
                self._counters[selected].program(value)
                self._restart_pacer_if_running()

    def read_word(self, offset: int) -> int:
        """A 16-bit read: BASE+offset is the low byte, BASE+offset+1 the high."""
        if offset == 0:
            return int(self._pop(1)[0]) if self._held else 0
        if offset == 16:
            return self._fifo_status()
        return self.read_byte(offset) | self.read_byte(offset + 1) << 8

    def read_words(self, offset: int, count: int) -> np.ndarray:
        """A string read of `count` words; at offset 0 it drains the FIFO (zeros once empty)."""
        if offset != 0:
            return np.array([self.read_word(offset) for _ in range(count)], dtype=np.uint16)
        taken = self._pop(min(count, self._held))
        if taken.size == count:
            return taken
        return np.concatenate([taken, np.zeros(count - taken.size, dtype=np.uint16)])

    def write_word(self, offset: int, value: int) -> None:
        """A 16-bit write: low byte to BASE+offset, high byte to BASE+offset+1."""
        self.write_byte(offset, value & 0xFF)
        self.write_byte(offset + 1, value >> 8)

    # --- time -----------------------------------------------------------------------------

    def advance(self, duration_s: float) -> None:
        """Let `duration_s` pass: finish conversions due by then, and move the world along."""
        end_s = self.time_s + max(duration_s, 0.0)
        if self._soft_start_s is not None and end_s >= self._soft_start_s + A_D_CONVERSION_S:
            self._finish_software_conversion()
        if self._pacing:
            due = math.floor((end_s - self._pacer_start_s) / self._period_s + 1e-9)
            if due > self._converted:
                self._convert(self._converted, due)
        self.time_s = end_s
        self._bring_world_to(end_s)

    # --- internals --------------------------------------------------------------------------

    def _status(self) -> int:
        busy = (
            self._soft_start_s is not None and self.time_s < self._soft_start_s + A_D_CONVERSION_S
        )
        unipolar = self._gain_code in UNIPOLAR_GAIN_CODES
        return (
            (0x80 if busy else 0)
            | (0x40 if unipolar else 0)
            | (0x20 if self.sixteen_single_ended else 0)
            | (0x10 if self._interrupt else 0)
            | (self._current_channel() & 0x0F)
        )

    def _fifo_status(self) -> int:
        word = self._held & 0x0FFF
        if self._held * 2 >= self.fifo_depth:
            word |= 0x2000
        if self._held == self.fifo_depth:
            word |= 0x4000
        if self._overrun:
            word |= 0x8000
        return word

    def _current_channel(self) -> int:
        if self._pacing:
            return self._low + self._converted % self._scanned()
        return self._mux_channel

    def _scanned(self) -> int:
        return (
            self._high - self._low + 1
            if self._high >= self._low
            else 16 - self._low + self._high + 1
        )

    def _channel_of(self, position: np.ndarray) -> np.ndarray:
        """Mux channel for positions within the scan (0 = low limit), wrapping past 15."""
        return (self._low + position) % 16

    def _set_scan_limits(self, low: int, high: int) -> None:
        self._low, self._high = low, high
        self._plan = None
        self._mux_channel = low
        self._held = 0
        self._overrun = False
        self._interrupt = False
        self._restart_pacer_if_running()

    def _set_control(self, value: int) -> None:
        was_internal = self._control & 0x03 == 0x03
        self._control = value
        internal = value & 0x03 == 0x03
        if internal and not was_internal:
            self._start_pacer()
        elif not internal:
            self._pacing = False

    def _start_pacer(self) -> None:
        first, second = self._counters[1].divisor, self._counters[2].divisor
        self._pacing = first is not None and second is not None
        if not self._pacing:
            return
        assert first is not None and second is not None
        self._period_s = first * second / self.clock_hz
        if self._period_s < A_D_CONVERSION_S:
            self._overrun = True  # pulses arrive faster than the A/D converts: samples are lost
        self._pacer_start_s = self.time_s
        self._plan = None
        self._converted = 0
        self._prepared = np.zeros(0, dtype=np.uint16)
        self._prepared_first = 0

    def _restart_pacer_if_running(self) -> None:
        if self._control & 0x03 == 0x03:
            self._start_pacer()

    def _software_trigger(self) -> None:
        if self._control & 0x03 in (0, 1) and self._soft_start_s is None:
            self._soft_start_s = self.time_s

    def _finish_software_conversion(self) -> None:
        assert self._soft_start_s is not None
        volts = self._sample(self._soft_start_s, 1, A_D_CONVERSION_S)[0]
        channel = self._mux_channel
        value = np.array([self._input_volts(volts, channel)])
        self._push(self._encode(value, np.array([channel]), self._input_gain[channel]))
        self._mux_channel = channel + 1 if channel != self._high else self._low
        self._mux_channel &= 0x0F
        self._soft_start_s = None

    def _convert(self, first: int, end: int) -> None:
        """Do conversions first..end-1 of the running pacer and push them into the FIFO."""
        if self.sample_hold:
            self._prepare_held_scans(end)
        else:
            self._prepare_single_samples(first, end)
        start = first - self._prepared_first
        self._push(self._prepared[start : end - self._prepared_first])
        self._prepared = self._prepared[end - self._prepared_first :]
        self._prepared_first = end
        self._converted = end

    def _prepare_held_scans(self, end: int) -> None:
        """Hold and encode every scan whose first conversion comes before conversion `end`."""
        plan = self._scan_plan()
        scanned = plan.channels.size
        ready_until = self._prepared_first + self._prepared.size
        first_scan = -(-ready_until // scanned)
        last_scan = (end - 1) // scanned
        if last_scan < first_scan:
            return
        count = last_scan - first_scan + 1
        scan_period = scanned * self._period_s
        held = self._sample(
            self._pacer_start_s + (first_scan * scanned + 1) * self._period_s, count, scan_period
        )
        volts = self._columns(held, plan.channels)
        words = np.empty(volts.size, dtype=np.uint16)
        _hold_and_encode(
            volts, plan.gains, plan.droop_v, plan.codes_per_volt, plan.code_offset, plan.tags, words
        )
        self._prepared = np.concatenate([self._prepared, words]) if self._prepared.size else words

    def _prepare_single_samples(self, first: int, end: int) -> None:
        """Sample each input at its own conversion instant (no sample & hold fitted)."""
        count = end - first
        samples = self._sample(
            self._pacer_start_s + (first + 1) * self._period_s, count, self._period_s
        )
        channels = self._channel_of(np.arange(first, end) % self._scanned())
        columns = np.minimum(channels, samples.shape[1] - 1)
        volts = samples[np.arange(count), columns]
        volts = np.where(channels < samples.shape[1], volts, 0.0)
        self._prepared = self._encode(volts, channels, self._input_gain[channels])
        self._prepared_first = first

    def _scan_plan(self) -> _ScanPlan:
        """Per-position channel, tag, gain and droop of the running scan, and its range (cached)."""
        plan = self._plan
        if plan is None:
            channels = self._channel_of(np.arange(self._scanned()))
            droop = self.droop_v_per_s * np.arange(channels.size) * self._period_s
            span = RANGES_BY_GAIN_CODE.get(self._gain_code)
            low, high = span if span is not None else (0.0, 0.0)
            codes_per_volt = 4096.0 / (high - low) if span is not None else 0.0
            plan = _ScanPlan(
                channels=channels,
                tags=channels.astype(np.uint16),
                gains=self._input_gain[channels],
                droop_v=droop if droop[-1] > DROOP_RESOLUTION_V else np.zeros(channels.size),
                codes_per_volt=codes_per_volt,
                code_offset=0.5 - low * codes_per_volt if span is not None else 0.0,
            )
            self._plan = plan
        return plan

    @staticmethod
    def _columns(held: np.ndarray, channels: np.ndarray) -> np.ndarray:
        """The held volts of `channels` (inputs the source does not have read 0 V)."""
        first, last = int(channels[0]), int(channels[-1])
        if last - first + 1 == channels.size and last < held.shape[1]:
            return held[:, first : last + 1]
        present = channels < held.shape[1]
        volts = np.zeros((held.shape[0], channels.size))
        volts[:, present] = held[:, channels[present]]
        return volts

    def _input_volts(self, volts: np.ndarray, channel: int) -> float:
        return float(volts[channel]) if channel < volts.shape[0] else 0.0

    def _encode(
        self, volts: np.ndarray, channels: np.ndarray, gain: np.ndarray | float
    ) -> np.ndarray:
        """12-bit offset-binary codes of gain x volts over the selected range, clipped, tagged.

        Rounds to the nearest code: floor(x + 1/2) after clipping to [0, 4095.5).
        """
        span = RANGES_BY_GAIN_CODE.get(self._gain_code)
        if span is None:
            codes = np.zeros(volts.shape, dtype=np.uint16)
        else:
            low, high = span
            codes_per_volt = 4096.0 / (high - low)
            scaled = volts * (gain * codes_per_volt)
            scaled += 0.5 - low * codes_per_volt
            np.clip(scaled, 0.0, 4095.499, out=scaled)
            codes = scaled.astype(np.uint16)
        codes <<= 4
        codes |= channels.astype(np.uint16)
        return codes

    def _push(self, words: np.ndarray) -> None:
        room = self.fifo_depth - self._held
        if words.size > room:
            self._overrun = True
            words = words[:room]
        self._fifo[self._held : self._held + words.size] = words
        self._held += words.size
        if self._held * 2 >= self.fifo_depth:
            self._interrupt = True

    def _pop(self, count: int) -> np.ndarray:
        taken = self._fifo[:count].copy()
        remaining = self._held - count
        self._fifo[:remaining] = self._fifo[count : self._held]
        self._held = remaining
        return taken

    def _sample(self, first_at_s: float, count: int, period_s: float) -> np.ndarray:
        """The inputs at the instants `first_at_s + k·period_s`, k = 0..count-1 (twin time).

        The world is left at the last of them. A world already past the first
        instant gives its samples from its own time on: late, never from before.
        """
        first_at_s = max(first_at_s, self._world_time_s)
        samples = self.source.acquire(count, period_s, first_at_s - self._world_time_s)
        if count:
            self._world_time_s = first_at_s + (count - 1) * period_s
        return samples

    def _bring_world_to(self, time_s: float) -> None:
        gap = time_s - self._world_time_s
        if gap > 1e-12:
            self.source.idle(gap)
            self._world_time_s = time_s
