"""A gripper driven from the companion computer by a Dynamixel servo (the paper's AX-12A), via dynamixel-sdk.

    gripper = DynamixelGripper("/dev/ttyUSB0", servo_id=1)   # VehicleError at once without the hardware
    vehicle = MavlinkVehicle("udpin:0.0.0.0:14550", gripper=gripper)
    vehicle.gripper(GripperCommand.CLOSE)                     # goes to the servo, not the autopilot

AX-12A, protocol 1.0: torque enable at address 24, goal position at 30, moving speed at 32, present
position at 36; positions 0-1023 over 300 degrees.
"""

from __future__ import annotations

from dronevla_cli.vehicle.base import VehicleError

PROTOCOL = 1.0
ADDR_TORQUE_ENABLE, ADDR_GOAL_POSITION, ADDR_MOVING_SPEED, ADDR_PRESENT_POSITION = 24, 30, 32, 36


class DynamixelGripper:
    """Open / close by goal position; `present_position()` reads the servo back."""

    def __init__(
        self,
        port: str,
        *,
        servo_id: int = 1,
        baud: int = 1_000_000,
        open_position: int = 512,
        closed_position: int = 820,
        speed: int = 300,
    ):
        try:
            from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler
        except ImportError:
            raise VehicleError("unavailable", "gripper", "dynamixel-sdk is not installed: pip install "
                               "'dronevla[mavlink]'") from None  # fmt: skip
        for name, pos in (("open_position", open_position), ("closed_position", closed_position)):
            if not 0 <= pos <= 1023:
                raise ValueError(f"{name} must be in 0-1023 (AX-12A), not {pos}")
        self._ok = COMM_SUCCESS
        self.servo_id, self.open_position, self.closed_position = servo_id, open_position, closed_position
        self.port = PortHandler(port)
        self.packets = PacketHandler(PROTOCOL)
        try:
            opened = self.port.openPort() and self.port.setBaudRate(baud)
        except Exception as exc:  # pyserial raises SerialException (an OSError) or ValueError
            raise VehicleError(
                "no hardware", "gripper", f"cannot open the Dynamixel port {port}: {exc}"
            ) from None
        if not opened:
            raise VehicleError(
                "no hardware", "gripper", f"cannot open the Dynamixel port {port} at {baud} baud"
            )
        self._write(1, ADDR_TORQUE_ENABLE, 1, "enable torque")
        self._write(2, ADDR_MOVING_SPEED, speed, "set the moving speed")

    def _write(self, size: int, address: int, value: int, what: str) -> None:
        fn = self.packets.write1ByteTxRx if size == 1 else self.packets.write2ByteTxRx
        result, error = fn(self.port, self.servo_id, address, value)
        if result != self._ok or error:
            why = (
                self.packets.getTxRxResult(result)
                if result != self._ok
                else self.packets.getRxPacketError(error)
            )
            raise VehicleError("failed", "gripper", f"servo {self.servo_id}: cannot {what}: {why}")

    def set_closed(self, closed: bool) -> None:
        """Move the fingers to the closed or the open position (returns once the servo has the goal)."""
        goal = self.closed_position if closed else self.open_position
        self._write(2, ADDR_GOAL_POSITION, goal, "set the goal position")

    def present_position(self) -> int:
        value, result, error = self.packets.read2ByteTxRx(self.port, self.servo_id, ADDR_PRESENT_POSITION)
        if result != self._ok or error:
            raise VehicleError("failed", "gripper", f"servo {self.servo_id}: cannot read its position")
        return int(value)

    def close(self) -> None:
        if self.port.is_open:
            self.port.closePort()
