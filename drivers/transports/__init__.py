"""Transports, one module per kind, chosen by the name the configuration gives.

- `port-io`: `port_io.DevPortIO` over `/dev/port` (the simulator supplies its
  own ISA bus with the same methods);
- `can`: `can_bus.open_can_bus(interface, channel, bitrate)`, any python-can interface;
- `serial`: `serial_line.open_serial_line(port, baudrate, timeout_s)`, a tty or pyserial URL.
"""

from __future__ import annotations

from drivers.transports.can_bus import SynchronousDelivery, attach_network, open_can_bus
from drivers.transports.port_io import DevPortIO, PortIO
from drivers.transports.serial_line import SerialLine, open_serial_line

__all__ = [
    "DevPortIO",
    "PortIO",
    "SerialLine",
    "SynchronousDelivery",
    "attach_network",
    "open_can_bus",
    "open_port_io",
    "open_serial_line",
]


def open_port_io(kind: str, path: str = "/dev/port") -> DevPortIO:
    """Open the port-I/O transport `kind` ("port-io" is the only hardware one)."""
    if kind != "port-io":
        raise ValueError(f"transport kind: expected 'port-io' for register access, got {kind!r}")
    return DevPortIO(path)
