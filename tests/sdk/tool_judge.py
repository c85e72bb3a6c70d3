"""ROBOTIS's Dynamixel SDK drives VADER's simulated tool servo as the gripper's driver does: in
current-based position mode, closing on a fruit, it stops there and pushes with its goal
current only; in position mode it would push with all its current limit.

Run by tests/tests/vendor_sdks.rs: `python tool_judge.py DEVICE ID FRUIT_RAD`, DEVICE the tool's
bus, ID its servo (at 0 rad, torque off), FRUIT_RAD where a fruit between the fingers stops it
(the tools close towards larger angles). Each check prints a line; the first that fails ends
the run with a status that is not 0.
"""

import sys
import time

from dynamixel_sdk import COMM_SUCCESS, PacketHandler, PortHandler
from judging import (CURRENT_LIMIT, CURRENT_POSITION_MODE, GOAL_CURRENT, GOAL_POSITION,
                     OPERATING_MODE, POSITION_MODE, PRESENT_CURRENT, PRESENT_POSITION,
                     TICKS_PER_RAD, TORQUE_ENABLE, check, signed)

DEVICE, ID, FRUIT_RAD = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
GRIP_UNITS = 111  # 300 mA at 2.69 mA a unit: the soft gripper's grip
fruit = round(FRUIT_RAD * TICKS_PER_RAD)

port, packets = PortHandler(DEVICE), PacketHandler(2.0)
check("opens the tool's bus", port.openPort() and port.setBaudRate(57600))


def write(size, address, value, what):
    result, error = {1: packets.write1ByteTxRx, 2: packets.write2ByteTxRx,
                     4: packets.write4ByteTxRx}[size](port, ID, address, value & ((1 << 8 * size) - 1))
    ok = result == COMM_SUCCESS and error == 0
    check(what, ok, "" if ok else
          f"{packets.getTxRxResult(result)}, {packets.getRxPacketError(error)}")


def settled(seconds=1.0):
    """Where the servo stands once it has stopped, and the current it pushes with."""
    time.sleep(seconds)
    position, r1, _ = packets.read4ByteTxRx(port, ID, PRESENT_POSITION)
    current, r2, _ = packets.read2ByteTxRx(port, ID, PRESENT_CURRENT)
    check("reads its position and current", r1 == COMM_SUCCESS and r2 == COMM_SUCCESS)
    return signed(position), signed(current, 2)


write(1, OPERATING_MODE, CURRENT_POSITION_MODE, "sets current-based position mode")
write(2, GOAL_CURRENT, GRIP_UNITS, "sets the grip current")
write(1, TORQUE_ENABLE, 1, "enables the torque")
write(4, GOAL_POSITION, fruit + 600, "commands the fingers closed past the fruit")
position, current = settled()
check("the fingers stop on the fruit", abs(position - fruit) <= 2, f"{position} for {fruit}")
check("and push with the grip current only", current == GRIP_UNITS, f"{current} units")

write(4, GOAL_POSITION, fruit - 400, "commands the fingers open")
position, current = settled()
check("they open freely and push no more", abs(position - (fruit - 400)) <= 2 and current == 0,
      f"at {position}, {current} units")

write(1, TORQUE_ENABLE, 0, "disables the torque to change mode")
write(1, OPERATING_MODE, POSITION_MODE, "sets position mode")
write(1, TORQUE_ENABLE, 1, "enables the torque")
write(4, GOAL_POSITION, fruit + 600, "commands the fingers closed past the fruit")
limit, _, _ = packets.read2ByteTxRx(port, ID, CURRENT_LIMIT)
position, current = settled()
check("in position mode they push with the whole current limit", abs(position - fruit) <= 2
      and current == limit, f"at {position}, {current} of {limit} units")

write(1, TORQUE_ENABLE, 0, "releases the servo")
port.closePort()
print("the SDK drove the simulated tool servo")
