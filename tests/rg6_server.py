"""An RG6 Compute Box for tests: pymodbus's own Modbus TCP server on loopback, its register map
the RG6's, and an action callback that moves the jaw and sets the busy and grip-detected bits.

    with RG6Box() as box:          # box.port: the server's free port on 127.0.0.1
        box.object_width_m = 0.05  # a grip stalls on an object 5 cm wide
"""

from __future__ import annotations

import asyncio
import gc
import threading
import warnings

from pymodbus.constants import ExcCodes
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from adapters.real import rg6_modbus as rg

DEVICE_ID = 65


async def _no_such_tool(*_):
    return ExcCodes.GATEWAY_NO_RESPONSE


class RG6Box:
    def __init__(self, port: int = 0, speed_m_s: float = 2.0, start_width_m: float = 0.10):
        self.port = port
        self.speed_m_s = speed_m_s                # jaw speed (fast: tests wait little)
        self.object_width_m: float | None = None  # a grip stops here with grip detected
        self.stuck = False                        # busy never clears (a jammed jaw)
        self.width_m = start_width_m
        self.commands: list[tuple[int, int, int]] = []   # (force, width, command) as the box received them
        self.writes = 0
        self._busy = False
        self._detected = False
        self._generation = 0
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._server: ModbusTcpServer | None = None
        self._regs: list[int] | None = None
        self._connections: list = []          # every connection the server accepted

    # ------------------------------------------------------------ lifecycle
    def __enter__(self) -> "RG6Box":
        self._thread.start()
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)
        self._loop.close()
        # pymodbus 3.16's server now and then orphans the transport of a connection its client
        # re-opened (tests/test_real_rg6.py's dropped link); collected here, the server's own leak
        # is not reported as the next test's. The driver's sockets are closed before this runs.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ResourceWarning)
            gc.collect()

    def _run(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(5)

    def start(self) -> None:
        """Serve on `port` (0: a free one)."""
        async def serve():
            device = SimDevice(id=DEVICE_ID, simdata=[SimData(0, count=1600, datatype=DataType.REGISTERS)],
                               action=self._action)
            # id 0: every other device id, answered as the Compute Box's gateway does for a tool
            # that is not there
            others = SimDevice(id=0, simdata=[SimData(0, count=1600, datatype=DataType.REGISTERS)],
                               action=_no_such_tool)
            server = ModbusTcpServer([device, others], address=("127.0.0.1", self.port))
            accept = server.handle_new_connection

            def accepted():
                connection = accept()
                self._connections.append(connection)
                return connection
            server.handle_new_connection = accepted
            asyncio.ensure_future(server.serve_forever())
            for _ in range(200):
                if server.transport is not None:
                    break
                await asyncio.sleep(0.005)
            self.port = server.transport.sockets[0].getsockname()[1]
            self._server = server
        self._run(serve())

    def drop_connections(self) -> None:
        """Close every connection from the box's side (a box that rebooted or a cable pulled and put
        back): the clients learn of it at their next request."""
        async def drop():
            for connection in list(self._server.active_connections.values()):
                connection.close()
        self._run(drop())

    def stop(self) -> None:
        """Drop every connection and stop listening."""
        if self._server is not None:
            server, self._server = self._server, None

            async def shutdown():
                await server.shutdown()
                # pymodbus 3.16 can leave an accepted connection's transport open past shutdown
                for connection in self._connections:
                    if connection.transport is not None:
                        connection.transport.close()
                self._connections.clear()

            self._run(shutdown())

    # ------------------------------------------------------------ the gripper
    async def _action(self, fc, start, address, count, regs, values):
        self._regs, self._start = regs, start
        if values is not None:   # a write: did it give the control register a command?
            self.writes += 1
            block = dict(zip(range(address, address + count), values))
            if block.get(rg.REG_CONTROL) == rg.CMD_GRIP and not self._busy:
                force = block.get(rg.REG_TARGET_FORCE, regs[rg.REG_TARGET_FORCE - start])
                width = block.get(rg.REG_TARGET_WIDTH, regs[rg.REG_TARGET_WIDTH - start])
                self.commands.append((force, width, rg.CMD_GRIP))
                self._busy, self._detected = True, False
                self._generation += 1
                asyncio.ensure_future(self._move(width / 10000.0, self._generation))
            elif block.get(rg.REG_CONTROL) == rg.CMD_STOP:
                self.commands.append((0, 0, rg.CMD_STOP))
                self.stuck, self._busy = False, False
        self._publish(regs, start)
        return None

    async def _move(self, target_m: float, generation: int) -> None:
        step = self.speed_m_s * 0.005
        while self._busy and not self.stuck and generation == self._generation:
            stop_at = target_m
            if self.object_width_m is not None and target_m < self.object_width_m < self.width_m + 1e-9:
                stop_at = self.object_width_m
            if abs(self.width_m - stop_at) <= step:
                self.width_m = stop_at
                self._detected = stop_at != target_m
                self._busy = False
                self._publish(self._regs, self._start)
                return
            else:
                self.width_m += step if stop_at > self.width_m else -step
            if self._regs is not None:
                self._publish(self._regs, self._start)
            await asyncio.sleep(0.005)

    def _publish(self, regs: list[int], start: int) -> None:
        regs[rg.REG_WIDTH - start] = int(round(self.width_m * 10000))
        regs[rg.REG_WIDTH_WITH_OFFSET - start] = int(round(self.width_m * 10000))
        regs[rg.REG_STATUS - start] = (rg.STATUS_BUSY if self._busy else 0) | \
                                      (rg.STATUS_GRIP_DETECTED if self._detected else 0)
