"""The player's handle on one serial bus through ``dynamixel_sdk`` (Protocol 2.0).

This only arranges SDK calls: PortHandler/PacketHandler, GroupSyncWrite for commands and the SDK's
sync-read transmit plus per-servo ``readRx`` for feedback (so each reply's error byte is seen, which
``GroupSyncRead.rxPacket`` drops). SDK result codes and error bytes become typed faults from
:mod:`hw_export.errors`, naming the servo. Reads are retried a bounded number of times.

Every status packet is checked against its request before it is used: the servo's ID, the status
instruction (0x55) and the number of parameter bytes (the SDK checks only the ID, so a late reply to an
earlier instruction, or one cut short, would otherwise be read as this one's). A reply that does not
fit is a :class:`~hw_export.errors.CorruptPacket` and is retried like a bad CRC. Before a retry the port
is drained: the player waits for a late reply to arrive and drops it, so that it can never be taken as
the answer to the retry (and the retry's answer as the next instruction's).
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
INST_PING = 0x01
STATUS_INSTRUCTION = 0x55          # the instruction byte of every status packet
PING_PARAMS = 3                    # model number (2 bytes) and firmware version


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
        """Hardware Error Status (70), or None when it cannot be read (one checked attempt)."""
        try:
            params, fault = self._transact(dxl_id, lambda: self.ph.readTx(self.port, dxl_id, ADDR_HARDWARE_ERROR, 1),
                                           1, "READ 70", check_alert=False)
        except PORT_ERRORS:
            self.port.is_using = False
            return None
        return params[0] if fault is None else None

    # timing of a drain ---------------------------------------------------------------------------
    @property
    def timeout_s(self) -> float:
        """How long the SDK waits for a status packet (s): 2 x latency + 2 ms, as the port handler."""
        return (2.0 * self.port.latency_ms + 2.0) / 1e3

    def drain(self, window_s: float) -> int:
        """Wait ``window_s`` seconds for replies still on their way (a late one, or the rest of a sync
        read's), then drop everything received. Returns the number of bytes dropped."""
        if window_s > 0:
            time.sleep(window_s)
        try:
            n = self.port.getBytesAvailable()
            self.port.clearPort()
        except PORT_ERRORS:
            self.port.is_using = False
            return 0
        return int(n or 0)

    def _drain_before_retry(self, fault: HardwareFault) -> None:
        """After a timeout the late reply may still come: wait one more timeout. After a corrupt or
        malformed reply only other replies can still be on the wire: wait one latency."""
        if isinstance(fault, ServoNotResponding):
            self.drain(self.timeout_s)
        else:
            self.drain((self.port.latency_ms + 2.0) / 1e3)

    # one checked status packet -------------------------------------------------------------------
    def _receive(self, dxl_id: int, n_params: int, what: str, check_alert: bool = True
                 ) -> tuple[list[int] | None, HardwareFault | None]:
        """The next status packet from ``dxl_id`` (another servo's is skipped, as the SDK does), checked:
        (its ``n_params`` parameter bytes, None) or (None, the fault)."""
        while True:
            pkt, res = self.ph.rxPacket(self.port, False)
            if res != sdk.COMM_SUCCESS or pkt[4] == dxl_id:
                break
        if res != sdk.COMM_SUCCESS:
            return None, self._fault(dxl_id, res, 0, what)
        got = (pkt[5] | pkt[6] << 8) - 4                    # LENGTH = instruction + error + params + CRC
        err = pkt[8]
        if err & 0x7F:                                      # an instruction error has no data to check
            return None, self._fault(dxl_id, res, err, what)
        if pkt[7] != STATUS_INSTRUCTION or got != n_params or len(pkt) < 11 + n_params:
            return None, CorruptPacket(
                f"{self.who(dxl_id)}: malformed status packet to {what} ({max(got, 0)} parameter bytes, "
                f"expected {n_params}): a reply cut short, or a late reply to another instruction",
                servo_id=dxl_id, joint=self.names.get(dxl_id))
        if check_alert:
            fault = self._fault(dxl_id, res, err, what)
            if fault is not None:
                return None, fault
        return list(pkt[9:9 + n_params]), None

    def _transact(self, dxl_id: int, send, n_params: int, what: str, check_alert: bool = True
                  ) -> tuple[list[int] | None, HardwareFault | None]:
        """Send one instruction (``send()`` returns an SDK result code) and receive its checked reply."""
        res = send()
        if res != sdk.COMM_SUCCESS:
            self.port.is_using = False
            return None, self._fault(dxl_id, res, 0, what)
        return self._receive(dxl_id, n_params, what, check_alert)

    def _with_retries(self, dxl_id: int, send, n_params: int, what: str) -> list[int]:
        """:meth:`_transact` retried (draining the port first) up to ``retries`` times; raises the fault."""
        timed_out = False
        for attempt in range(self.retries + 1):
            try:
                params, fault = self._transact(dxl_id, send, n_params, what)
            except PORT_ERRORS as e:
                self.port.is_using = False
                raise self._port_fault(e, what) from None
            if fault is None:
                if timed_out:               # the late reply may have been this one: drop a second copy
                    self.drain((self.port.latency_ms + 2.0) / 1e3)
                return params
            if isinstance(fault, ServoErrorStatus) or attempt == self.retries:
                raise fault
            timed_out = timed_out or isinstance(fault, ServoNotResponding)
            self.retries_used += 1
            self._drain_before_retry(fault)
        raise AssertionError("unreachable")

    def _port_fault(self, e: BaseException, what: str) -> PortFault:
        return PortFault(f"port {self.port_name}: {what} failed: {type(e).__name__}: {e}")

    # instructions --------------------------------------------------------------------------------
    def ping(self, dxl_id: int) -> tuple[int, int, int]:
        """(model number, SDK result, error byte) of one checked PING; never raises for a silent servo
        (a malformed reply gives COMM_RX_CORRUPT, after the port is drained)."""
        def send():
            tx = [0] * 10
            tx[4], tx[5], tx[6], tx[7] = dxl_id, 3, 0, INST_PING
            res = self.ph.txPacket(self.port, tx)
            if res == sdk.COMM_SUCCESS:
                self.port.setPacketTimeout(11 + PING_PARAMS)
            return res
        try:
            params, fault = self._transact(dxl_id, send, PING_PARAMS, "PING", check_alert=False)
        except PORT_ERRORS as e:
            self.port.is_using = False
            raise self._port_fault(e, "PING") from None
        if fault is None:
            return params[0] | params[1] << 8, sdk.COMM_SUCCESS, 0
        if isinstance(fault, ServoNotResponding):
            self.drain(self.timeout_s)          # a late reply must not answer the next instruction
            return 0, sdk.COMM_RX_TIMEOUT, 0
        if isinstance(fault, CorruptPacket):
            self._drain_before_retry(fault)
            return 0, sdk.COMM_RX_CORRUPT, 0
        return 0, (sdk.COMM_RX_CORRUPT if isinstance(fault, ServoErrorStatus) else sdk.COMM_TX_FAIL), 0

    def read(self, dxl_id: int, address: int, size: int, signed: bool = False) -> int:
        """One register of ``size`` bytes, checked and retried; raises a fault naming the servo."""
        data = self._with_retries(dxl_id, lambda: self.ph.readTx(self.port, dxl_id, address, size), size,
                                  f"READ {address}")
        return from_bytes(data, signed)

    def write(self, dxl_id: int, address: int, size: int, value: int) -> None:
        """Write and wait for the (checked) status packet, retried; raises a fault naming the servo."""
        def send():
            res = self.ph.writeTxOnly(self.port, dxl_id, address, size, to_bytes(value, size))
            if res == sdk.COMM_SUCCESS:
                self.port.setPacketTimeout(11)
            return res
        self._with_retries(dxl_id, send, 0, f"WRITE {address}")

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
        timed_out = False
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
                    data, fault = self._receive(i, size, f"SYNC READ {address}")
                    if fault is not None:
                        break
                    out[i] = bytes(data)
            except PORT_ERRORS as e:
                self.port.is_using = False
                raise self._port_fault(e, "SYNC READ") from None
            if fault is None:
                if timed_out:               # a late reply may have stood in for one of these: drop copies
                    self.drain((self.port.latency_ms + 2.0) / 1e3)
                return out
            if isinstance(fault, ServoErrorStatus) or attempt == self.retries:
                raise fault
            timed_out = timed_out or isinstance(fault, ServoNotResponding)
            self.retries_used += 1
            self._drain_before_retry(fault)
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
        confirmed = [dxl_id for dxl_id in sent if self._confirm_torque_off(dxl_id)]
        return sent, confirmed

    def _confirm_torque_off(self, dxl_id: int) -> bool:
        """Read Torque Enable back (checked, one retry); write 0 again and re-read if it is still on.
        True when the servo reports torque off."""
        def torque() -> int | None:
            for attempt in range(2):
                try:
                    params, fault = self._transact(
                        dxl_id, lambda: self.ph.readTx(self.port, dxl_id, ADDR_TORQUE_ENABLE, 1), 1,
                        "READ 64", check_alert=False)
                except PORT_ERRORS:
                    self.port.is_using = False
                    return None
                if fault is None:
                    return params[0]
                if attempt == 0:
                    self._drain_before_retry(fault)
            return None
        v = torque()
        if v == 1:
            self.write_no_reply(dxl_id, ADDR_TORQUE_ENABLE, 1, 0)
            self.drain((self.port.latency_ms + 2.0) / 1e3)
            v = torque()
        return v == 0
