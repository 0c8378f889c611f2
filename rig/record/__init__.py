"""Recording a run to one self-describing HDF5 log, off the tick.

The runtime declares the run once, hands blocks over from the tick without
waiting, and closes with the final status::

    from rig.record import ChannelSpec, ClockedGroup, RunInfo, RunRecorder, append_results

    analog = ClockedGroup(
        "analog", kind="channels", rate_hz=25_000.0, has_raw=True,
        channels=[ChannelSpec("thrust_rod", "lbf", sensor="Sensotec AL417EP",
                              calibration='{"kind": "bridge", ...}', source="das16:0",
                              full_scale="100 kip"), ...],
    )
    drive = ClockedGroup("drive", kind="channels", rate_hz=1000.0, channels=[...])
    control = ClockedGroup("control", kind="control", rate_hz=1000.0, channels=[...])
    info = RunInfo(run_id, experiment="friction", backend="sim", seed=7,
                   software_version=rig.__version__, stand="roller-screw-tvc",
                   stand_toml=stand_text, params_toml=params_text)

    with RunRecorder(f"runs/{run_id}.h5", info, [analog, drive, control]) as recorder:
        recorder.step_started(0, "preload", "hold", t_start_s=0.0)
        # every tick:
        recorder.append("analog", values_f32, raw_u16)    # (n_scans, 13) each
        recorder.append("drive", drive_block)             # (n, 4)
        recorder.append("control", control_block)         # (1, n_control)
        recorder.event(t_s, "trip", "limit", "safety", "rod_force above 105 kip")
        # ...
        recorder.step_finished(0, t_end_s=12.5, outcome="passed")
        recorder.cycles("transverse", cycle_index, t_s, peak, valley, units="lbf")
        recorder.close("tripped")   # completed | tripped | aborted; `with` closes
                                    # as completed, or aborted on an exception

    # the experiment's analysis reads the closed log, then:
    append_results(f"runs/{run_id}.h5", {"friction": {"coulomb_in_lbf": 4.1}})

`recorder.results(...)` queues results during the run instead, if they are
known before the close.

Every call copies its data and returns; a writer thread appends to the file,
flushes it every `flush_interval_s` (1 s) and reopens it every
`reopen_interval_s` (300 s) or `reopen_every_bytes` (1 GiB) to keep memory
flat. `recorder.flush()` waits
until everything queued is on disk (for step boundaries, not the tick).
When the writer falls behind, the run's events say so and nothing is
dropped (docs/decisions/0153). The log layout is in `rig.record.layout` and
docs/log-format.md.
"""

from rig.record.layout import FORMAT_NAME, FORMAT_VERSION
from rig.record.recorder import (
    MIN_ROOM_BYTES,
    LogShortOfRoomError,
    LogWriterBehindError,
    RecorderError,
    RecorderStats,
    RunRecorder,
)
from rig.record.spec import (
    FINAL_STATUSES,
    ChannelSpec,
    ClockedGroup,
    Panel,
    RunInfo,
    default_panels,
    panels_from_json,
    panels_to_json,
)
from rig.record.writer import LogWriter, append_results, room_bytes

__all__ = [
    "FINAL_STATUSES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "MIN_ROOM_BYTES",
    "ChannelSpec",
    "ClockedGroup",
    "LogShortOfRoomError",
    "LogWriter",
    "LogWriterBehindError",
    "Panel",
    "RecorderError",
    "RecorderStats",
    "RunInfo",
    "RunRecorder",
    "append_results",
    "default_panels",
    "panels_from_json",
    "panels_to_json",
    "room_bytes",
]
