"""The player's handle on one serial bus through ``dynamixel_sdk`` (Protocol 2.0).

This only arranges SDK calls: PortHandler/PacketHandler, GroupSyncWrite for commands and the SDK's
sync-read transmit plus per-servo ``readRx`` for feedback (so each reply's error byte is seen, which
``GroupSyncRead.rxPacket`` drops). SDK result codes and error bytes become typed faults from
:mod:`hw_export.errors`, naming the servo. Reads are retried a bounded number of times.
"""
from __future__ import annotations

import termios
import time

import dynamixel_sdk as sdk
import serial

from hw_export.errors import CorruptPacket, HardwareFault, PortFault, ServoErrorStatus, ServoNotResponding
from hw_export.models import describe_hardware_error
from hw_export.units import from_bytes, to_bytes

PORT_ERRORS = (OSError, termios.error, serial.SerialException, AttributeError, TypeError, ValueError)
ADDR_TORQUE_ENABLE = 64
ADDR_HARDWARE_ERROR = 70


class LatencyPortHandler(sdk.PortHandler):
    """``PortHandler`` whose read timeout uses a per-port latency (ms) instead of the module's
    ``LATENCY_TIMER`` (same formula as the SDK: tx time + 2 x latency + 2 ms)."""

    def __init__(self, port_name: str, latency_ms: float):
        super().__init__(port_name)
        self.latency_ms = float(latency_ms)

    def setPacketTimeout(self, packet_length):
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_ms * 2.0 + 2.0


class SdkBus:
    """One open port. ``names`` maps servo id -> joint name for messages."""

    def __init__(self, port_name: str, baudrate: int, *, latency_ms: float = 16.0, retries: int = 2,
                 names: dict[int, str] | None = None, sleep_on_wire: bool = False):
        self.port_name = port_name
        self.baudrate = baudrate
        self.retries = retries
        self.names = dict(names or {})
        self.port = LatencyPortHandler(port_name, latency_ms)
        self.ph = sdk.PacketHandler(2.0)
        self.retries_used = 0
        # True: sleep through the known wire time of a SYNC READ (and of a sync write still being sent)
        # before the SDK polls for replies. Saves a CPU, but a normal-priority thread on a busy machine
        # can wake late, so the player only does it when it runs real-time.
        self.sleep_on_wire = sleep_on_wire
        self._read_timeout_s: float | None = None
        self._wire_free_at = 0.0           # when the last instruction sent has left the wire (monotonic s)
        self._writers: dict[tuple[int, int], sdk.GroupSyncWrite] = {}
        self._readers: dict[tuple[int, int, tuple[int, ...]], sdk.GroupSyncRead] = {}

    # port ----------------------------------------------------------------------------------------
    def open(self) -> None:
        """Open the port; raises :class:`PortFault` when it cannot."""
        try:
            ok = self.port.openPort() and self.port.setBaudRate(self.baudrate)
        except PORT_ERRORS as e:
            raise PortFault(f"cannot open port {self.port_name}: {e}") from None
        if not ok:
            raise PortFault(f"cannot open port {self.port_name} at {self.baudrate} baud")
        if self._read_timeout_s is not None:
            self.port.ser.timeout = self._read_timeout_s

    def close(self) -> None:
        try:
            if self.port.is_open:
                self.port.closePort()
        except PORT_ERRORS:
            pass
        self.port.is_open = False

    def reopen(self) -> None:
        self.close()
        self.port.is_using = False
        self.open()

    def blocking_reads(self, timeout_s: float = 0.0002) -> None:
        """Make the SDK's polling reads wait in select() up to ``timeout_s`` instead of spinning (the
        SDK opens the port with timeout 0), and sleep through known wire time: for a real-time thread,
        which must not busy-wait."""
        self._read_timeout_s = timeout_s
        self.sleep_on_wire = True
        if self.port.ser is not None:
            self.port.ser.timeout = timeout_s

    @property
    def is_open(self) -> bool:
        ser = self.port.ser
        return bool(self.port.is_open and ser is not None and ser.is_open)

    def who(self, dxl_id: int) -> str:
        name = self.names.get(dxl_id)
        return f"servo {dxl_id} ({name})" if name else f"servo {dxl_id}"

    # results -> faults ---------------------------------------------------------------------------
    def _fault(self, dxl_id: int, result: int, error: int, what: str) -> HardwareFault | None:
        joint = self.names.get(dxl_id)
        if result == sdk.COMM_RX_TIMEOUT:
            return ServoNotResponding(f"{self.who(dxl_id)}: no status packet to {what} (timeout)",
                                      servo_id=dxl_id, joint=joint)
        if result == sdk.COMM_RX_CORRUPT:
            return CorruptPacket(f"{self.who(dxl_id)}: corrupt status packet to {what} (CRC error)",
                                 servo_id=dxl_id, joint=joint)
        if result != sdk.COMM_SUCCESS:
            return PortFault(f"{self.who(dxl_id)}: {what} failed: {self.ph.getTxRxResult(result)}",
                             servo_id=dxl_id, joint=joint)
        if error & 0x80:
            bits = self.hardware_error(dxl_id)
            desc = describe_hardware_error(bits) if bits is not None else "unreadable"
            return ServoErrorStatus(f"{self.who(dxl_id)}: hardware error status: {desc} "
                                    f"(Hardware Error Status 0x{(bits or 0):02X})",
                                    servo_id=dxl_id, joint=joint, hardware_error=bits or 0)
        if error:
            return ServoErrorStatus(f"{self.who(dxl_id)}: {what} refused: {self.ph.getRxPacketError(error)}",
                                    servo_id=dxl_id, joint=joint)
        return None

    def hardware_error(self, dxl_id: int) -> int | None:
        """Hardware Error Status (70), or None when it cannot be read."""
        try:
            v, res, _ = self.ph.read1ByteTxRx(self.port, dxl_id, ADDR_HARDWARE_ERROR)
        except PORT_ERRORS:
            return None
        return v if res == sdk.COMM_SUCCESS else None

    def _port_fault(self, e: BaseException, what: str) -> PortFault:
        return PortFault(f"port {self.port_name}: {what} failed: {type(e).__name__}: {e}")

    # instructions --------------------------------------------------------------------------------
    def ping(self, dxl_id: int) -> tuple[int, int, int]:
        """(model number, SDK result, error byte); never raises for a silent servo."""
        try:
            return self.ph.ping(self.port, dxl_id)
        except PORT_ERRORS as e:
            raise self._port_fault(e, "PING") from None

    def read(self, dxl_id: int, address: int, size: int, signed: bool = False) -> int:
        what = f"READ {address}"
        for attempt in range(self.retries + 1):
            try:
                data, res, err = self.ph.readTxRx(self.port, dxl_id, address, size)
            except PORT_ERRORS as e:
                raise self._port_fault(e, what) from None
            fault = self._fault(dxl_id, res, err, what)
            if fault is None:
                return from_bytes(data[:size], signed)
            if isinstance(fault, ServoErrorStatus) or attempt == self.retries:
                raise fault
            self.retries_used += 1
        raise AssertionError("unreachable")

    def write(self, dxl_id: int, address: int, size: int, value: int) -> None:
        what = f"WRITE {address}"
        for attempt in range(self.retries + 1):
            try:
                res, err = self.ph.writeTxRx(self.port, dxl_id, address, size, to_bytes(value, size))
            except PORT_ERRORS as e:
                raise self._port_fault(e, what) from None
            fault = self._fault(dxl_id, res, err, what)
            if fault is None:
                return
            if isinstance(fault, ServoErrorStatus) or attempt == self.retries:
                raise fault
            self.retries_used += 1

    def write_no_reply(self, dxl_id: int, address: int, size: int, value: int) -> bool:
        """Fire-and-forget write (used by the safe stop); False if it could not be sent."""
        try:
            res = self.ph.writeTxOnly(self.port, dxl_id, address, size, to_bytes(value, size))
        except PORT_ERRORS:
            self.port.is_using = False
            return False
        return res == sdk.COMM_SUCCESS

    def sync_write(self, address: int, size: int, rows: dict[int, list[int]]) -> None:
        """One GroupSyncWrite of ``size`` bytes per servo (``rows``: id -> bytes)."""
        key = (address, size)
        w = self._writers.get(key)
        if w is None:
            w = self._writers[key] = sdk.GroupSyncWrite(self.port, self.ph, address, size)
        for dxl_id, data in rows.items():
            if not w.changeParam(dxl_id, data):
                w.addParam(dxl_id, data)
        try:
            res = w.txPacket()
        except PORT_ERRORS as e:
            self.port.is_using = False
            raise self._port_fault(e, "SYNC WRITE") from None
        self._wire_free_at = time.monotonic() + (14 + len(w.param)) * 10.0 / self.baudrate
        if res != sdk.COMM_SUCCESS:
            raise PortFault(f"port {self.port_name}: SYNC WRITE failed: {self.ph.getTxRxResult(res)}")

    def sync_read(self, address: int, size: int, ids: tuple[int, ...]) -> dict[int, bytes]:
        """SYNC READ of ``size`` bytes from each id; retried, then a fault naming the first bad servo."""
        key = (address, size, ids)
        wire_s = ((14 + len(ids)) + len(ids) * (11 + size)) * 10.0 / self.baudrate
        queued_s = max(0.0, self._wire_free_at - time.monotonic())     # a sync write still on the wire
        r = self._readers.get(key)
        if r is None:
            r = self._readers[key] = sdk.GroupSyncRead(self.port, self.ph, address, size)
            for i in ids:
                r.addParam(i)
        for attempt in range(self.retries + 1):
            out: dict[int, bytes] = {}
            fault = None
            try:
                res = r.txPacket()
                if res != sdk.COMM_SUCCESS:
                    raise PortFault(f"port {self.port_name}: SYNC READ failed: {self.ph.getTxRxResult(res)}")
                wait_s = queued_s + wire_s - 0.0005 if self.sleep_on_wire else wire_s - 0.0005
                if wait_s > 0.0005:                  # sleep through most of the known wire time
                    time.sleep(wait_s)
                queued_s = 0.0
                for i in ids:
                    data, res, err = self.ph.readRx(self.port, i, size)
                    fault = self._fault(i, res, err, f"SYNC READ {address}")
                    if fault is not None:
                        break
                    out[i] = bytes(data[:size])
            except PORT_ERRORS as e:
                self.port.is_using = False
                raise self._port_fault(e, "SYNC READ") from None
            if fault is None:
                return out
            if isinstance(fault, ServoErrorStatus) or attempt == self.retries:
                raise fault
            self.retries_used += 1
        raise AssertionError("unreachable")

    def torque_off_all(self, ids) -> tuple[list[int], list[int]]:
        """Send Torque Enable = 0 to every id (twice, no reply awaited), then read it back once each.

        Returns (ids it could send to, ids that confirmed torque off). A servo whose replies are lost
        still obeys the write; it is just not confirmed.
        """
        sent = []
        for dxl_id in ids:
            ok = self.write_no_reply(dxl_id, ADDR_TORQUE_ENABLE, 1, 0)
            ok = self.write_no_reply(dxl_id, ADDR_TORQUE_ENABLE, 1, 0) or ok
            if ok:
                sent.append(dxl_id)
        # the servos still answer those writes (status return level 2): let the replies arrive, then
        # drop them, or the read-back below would parse a stale WRITE status as the register value
        reply_bytes = 11 * 2 * len(sent)
        time.sleep(max(0.005, 2.0 * reply_bytes * 10 / max(self.baudrate, 1)) + min(self.port.latency_ms, 100.0) / 1e3)
        try:
            self.port.clearPort()
        except PORT_ERRORS:
            self.port.is_using = False
        confirmed = []
        for dxl_id in sent:
            try:
                v, res, _ = self.ph.read1ByteTxRx(self.port, dxl_id, ADDR_TORQUE_ENABLE)
                if res == sdk.COMM_SUCCESS and v == 1:
                    self.ph.write1ByteTxRx(self.port, dxl_id, ADDR_TORQUE_ENABLE, 0)
                    v, res, _ = self.ph.read1ByteTxRx(self.port, dxl_id, ADDR_TORQUE_ENABLE)
            except PORT_ERRORS:
                self.port.is_using = False
                continue
            if res == sdk.COMM_SUCCESS and v == 0:
                confirmed.append(dxl_id)
        return sent, confirmed
