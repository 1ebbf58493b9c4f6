"""The WP231's side of the Modbus wire: a pymodbus TCP server on its own event-loop thread.

The force is encoded into the registers when a request reads them (pymodbus' SimDevice
action), from `set_force_n`'s value or a given source (the shared memory of a scan loop in
another process): updating it costs the simulator no hop onto the server's loop.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable

from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from drivers.config import LoadCellConfig
from drivers.loadcell.wp231 import encode_force_n, register_count


class LoadCellServer:
    """Serves the axle force at the configured register; `set_force_n` updates it."""

    def __init__(self, config: LoadCellConfig, force_source: Callable[[], float] | None = None) -> None:
        self.config = config
        self._force_n = 0.0
        self._force_source = force_source or (lambda: self._force_n)
        self._count = register_count(config)
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="loadcell-server", daemon=True)
        self._thread.start()
        self._server: ModbusTcpServer | None = None

    def _run(self, coro, timeout: float = 5.0):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout)

    def start(self) -> LoadCellServer:
        async def start() -> None:
            end = self.config.register + register_count(self.config)
            device = SimDevice(id=self.config.device_id, action=self._on_access,
                               simdata=[SimData(0, count=end + 16, values=0, datatype=DataType.REGISTERS)])
            self._server = ModbusTcpServer(device, address=(self.config.host, self.config.port))
            await self._server.serve_forever(background=True)

        self._run(start())
        return self

    async def _on_access(self, function_code: int, start_address: int, address: int, count: int,
                         registers: list[int], set_values: list[int] | list[bool] | None) -> None:
        at = self.config.register - start_address
        registers[at:at + self._count] = encode_force_n(self.config, self._force_source())

    def set_force_n(self, force_n: float) -> None:
        """The force the next read returns."""
        self._force_n = float(force_n)

    def stop(self) -> None:
        """Take the load cell offline (the server closes its connections)."""
        if self._server is not None:
            self._run(self._server.shutdown())
            self._server = None

    @property
    def running(self) -> bool:
        return self._server is not None

    def close(self) -> None:
        self.stop()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)

    def __enter__(self) -> LoadCellServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
