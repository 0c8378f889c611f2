"""`rig sim drive`: a drive twin on any python-can interface until Ctrl-C; bad input exits 2."""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import threading
import time

import can

from drivers.drive402 import Cia402Driver, Cia402Params, OperatingMode
from rig.cli import main
from rig.cli.sim_cmd import _drive
from sim_backend import start_drive_twin
from sim_backend.twins.cia402_drive import DEFAULT_EDS


def test_an_unknown_interface_is_bad_input() -> None:
    assert main(["sim", "drive", "--interface", "no-such-interface", "--channel", "x"]) == 2


def test_a_node_id_out_of_range_is_bad_input() -> None:
    assert (
        main(["sim", "drive", "--interface", "virtual", "--channel", "x", "--node-id", "200"]) == 2
    )


def test_a_bit_rate_out_of_range_is_bad_input() -> None:
    arguments = ["sim", "drive", "--interface", "virtual", "--channel", "x", "--bitrate", "-5"]
    assert main(arguments) == 2


def test_an_interface_whose_vendor_library_is_missing_is_bad_input() -> None:
    assert main(["sim", "drive", "--interface", "kvaser", "--channel", "0"]) == 2


def test_a_missing_config_is_bad_input() -> None:
    arguments = ["sim", "drive", "--interface", "virtual", "--channel", "x", "--config", "no.toml"]
    assert main(arguments) == 2


def test_an_outside_master_drives_the_served_twin() -> None:
    stop = threading.Event()
    arguments = argparse.Namespace(
        interface="virtual",
        channel="sim-cmd-served",
        bitrate=1_000_000,
        node_id=5,
        config="configs/stand.toml",
    )
    outcome: list[int] = []
    server = threading.Thread(target=lambda: outcome.append(_drive(arguments, stop)), daemon=True)
    server.start()
    bus = can.Bus(interface="virtual", channel="sim-cmd-served")
    driver = Cia402Driver(
        bus, Cia402Params(eds_path=DEFAULT_EDS, node_id=5, response_timeout_s=1.0)
    )
    try:
        deadline = time.monotonic() + 20.0
        while True:
            try:
                driver.start()
                break
            except Exception:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.1)
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_VELOCITY)
        driver.enable()
        driver.set_velocity_rad_s(20.0)
        feedback = driver.run_until(lambda f: abs(f.speed_rad_s - 20.0) < 0.1, 3000)
        assert feedback.state == "OPERATION ENABLED"
    finally:
        driver.close()
        bus.shutdown()
        stop.set()
        server.join(timeout=10.0)
    assert outcome == [0]


def test_the_unloaded_motor_is_the_default_actuator() -> None:
    master, drive = (can.Bus(interface="virtual", channel="sim-default-motor") for _ in range(2))
    twin = start_drive_twin(drive)
    driver = Cia402Driver(master, Cia402Params(eds_path=DEFAULT_EDS, response_timeout_s=1.0))
    try:
        driver.start()
        driver.set_mode(OperatingMode.CYCLIC_SYNCHRONOUS_TORQUE)
        driver.enable()
        driver.set_torque_nm(3.0)
        feedback = driver.run_until(lambda f: f.speed_rad_s > 5.0, 2000)
        assert feedback.current_a > 0.5
    finally:
        driver.close()
        twin.stop()
        master.shutdown()
        drive.shutdown()


def test_ctrl_c_stops_the_command_cleanly() -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "rig", "sim", "drive", "--interface", "virtual", "--channel", "cli"],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        env={**os.environ, "COLUMNS": "200"},
    )
    try:
        assert process.stderr is not None
        seen = b""
        deadline = time.monotonic() + 60.0
        while b"Ctrl-C to stop" not in seen and time.monotonic() < deadline:
            ready, _, _ = select.select([process.stderr], [], [], 1.0)
            if ready:
                seen += os.read(process.stderr.fileno(), 4096)
        assert b"drive twin: node 1 on virtual cli" in seen
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30.0) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
