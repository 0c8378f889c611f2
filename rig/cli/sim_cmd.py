"""`rig sim drive`: run a device twin on its own for an outside master."""

from __future__ import annotations

import argparse
import signal
import threading

from rig.cli.common import console
from rig.errors import RigInputError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the `sim` command group."""
    sim = subparsers.add_parser("sim", help="run a simulated device on its own")
    actions = sim.add_subparsers(dest="sim_command", required=True, metavar="DEVICE")
    drive = actions.add_parser(
        "drive",
        help="a CiA 402 drive twin on a python-can bus",
        description="Run the stand's CiA 402 drive twin (unloaded motor) on any python-can"
        " interface until Ctrl-C, for an outside CANopen master.",
    )
    drive.add_argument(
        "--interface", required=True, help="python-can interface (socketcan, slcan, pcan, ...)"
    )
    drive.add_argument(
        "--channel", required=True, help="the interface's channel (can0, /dev/ttyACM0@1000000, ...)"
    )
    drive.add_argument("--node-id", type=int, default=1, help="CANopen node ID 1..127 (default 1)")
    drive.add_argument(
        "--config",
        default="configs/stand.toml",
        metavar="STAND.toml",
        help="stand config: its motor and its drive's EDS (default configs/stand.toml)",
    )
    drive.add_argument(
        "--bitrate", type=int, default=1_000_000, help="bit rate where the interface needs one"
    )
    drive.set_defaults(handler=_drive)


#: Highest bit rate accepted (CAN FD's data phase); the stand's bus runs at 1 Mbit/s.
MAX_BITRATE = 8_000_000


def _drive(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """Serve until Ctrl-C (or until `stop` is set, for tests)."""
    # the CLI starts fast: CAN and the plant load only for this command
    from drivers.transports.can_bus import open_can_bus  # noqa: PLC0415
    from rig.backends.plant_parameters import plant_parameters  # noqa: PLC0415
    from rig.config import Cia402Device, ConfigError, eds_problems, load_stand  # noqa: PLC0415
    from sim_backend import start_drive_twin  # noqa: PLC0415
    from sim_backend.plant import UnloadedMotor  # noqa: PLC0415

    if not 1 <= args.node_id <= 127:
        raise RigInputError(f"--node-id: a CANopen node ID is 1..127, got {args.node_id}")
    if not 0 < args.bitrate <= MAX_BITRATE:
        raise RigInputError(
            f"--bitrate: expected 1 to {MAX_BITRATE} bit/s (the stand's bus: 1000000),"
            f" got {args.bitrate}"
        )
    stand = load_stand(args.config)
    drives = [name for name, device in stand.devices.items() if isinstance(device, Cia402Device)]
    if not drives:
        raise RigInputError(f"{args.config}: no CiA 402 drive among the devices")
    problems = eds_problems(stand)
    if problems:
        raise ConfigError(f"{stand.source}: {problems[0]}")
    parameters = plant_parameters(stand)
    motor = UnloadedMotor(parameters.motor, parameters.drive)
    try:
        bus = open_can_bus(args.interface, args.channel, args.bitrate)
    except (
        Exception
    ) as exc:  # python-can backends fail in their own ways (a missing vendor library)
        raise RigInputError(
            f"--interface {args.interface} --channel {args.channel}: cannot open the bus:"
            f" {type(exc).__name__}: {exc}"
        ) from None
    waiting = stop if stop is not None else threading.Event()
    previous = signal.getsignal(signal.SIGINT)
    if stop is None:
        # Ctrl-C only sets the event: no KeyboardInterrupt can land inside a twin's lock.
        signal.signal(signal.SIGINT, lambda signum, frame: waiting.set())
    try:
        twin = start_drive_twin(bus, args.node_id, motor, eds_path=stand.eds_path(drives[0]))
        try:
            console.print(
                f"drive twin: node {args.node_id} on {args.interface} {args.channel}"
                f" ({twin.nmt_state}); Ctrl-C to stop"
            )
            while not waiting.wait(0.2):
                pass
            console.print("drive twin: stopping")
        finally:
            twin.stop()
    finally:
        bus.shutdown()
        if stop is None:
            signal.signal(signal.SIGINT, previous)
    return 0
