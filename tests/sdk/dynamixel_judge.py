"""ROBOTIS's Dynamixel SDK (PyPI dynamixel-sdk) against VADER's simulated Dynamixel bus.

Run by tests/tests/vendor_sdks.rs with the SDKs' virtual environment (.deps/sdk, made by
./setup): `python dynamixel_judge.py DEVICE ID...`, DEVICE the bus's pseudo-terminal (as
`vader simulate dynamixel` prints it), the ids its XL330-M288 servos answer to, all starting at
0 rad with torque off. Each check prints a line; the first that fails raises, and the exit
status is not 0. Control-table addresses are the XL330's (ROBOTIS e-Manual), in judging.py.
"""

import sys
import time

from dynamixel_sdk import (COMM_RX_TIMEOUT, COMM_SUCCESS, GroupSyncRead, GroupSyncWrite,
                           PacketHandler, PortHandler)
from judging import (ACCESS_ERROR, GOAL_POSITION, MODEL_NUMBER, OPERATING_MODE,
                     PRESENT_POSITION, TORQUE_ENABLE, XL330_M288, check, signed)

DEVICE, IDS = sys.argv[1], [int(i) for i in sys.argv[2:]]

port, packets = PortHandler(DEVICE), PacketHandler(2.0)
check("opens the bus", port.openPort())
check("sets the baud rate", port.setBaudRate(57600))

for dxl in IDS:
    model, result, error = packets.ping(port, dxl)
    check(f"pings servo {dxl}", result == COMM_SUCCESS and error == 0 and model == XL330_M288,
          f"{packets.getTxRxResult(result)}, error {error}, model {model}")
found, result = packets.broadcastPing(port)
check("a broadcast ping finds every servo",
      result == COMM_SUCCESS and sorted(found) == sorted(IDS), f"{found}")
absent = max(IDS) + 1
_, result, _ = packets.ping(port, absent)
check(f"servo {absent}, absent, does not answer", result == COMM_RX_TIMEOUT,
      packets.getTxRxResult(result))

model, result, error = packets.read2ByteTxRx(port, IDS[0], MODEL_NUMBER)
check("reads a 2-byte item", result == COMM_SUCCESS and model == XL330_M288, f"{model}")
position, result, error = packets.read4ByteTxRx(port, IDS[0], PRESENT_POSITION)
check("reads a 4-byte item", result == COMM_SUCCESS and error == 0 and signed(position) == 0,
      f"{signed(position)}")

result, error = packets.write2ByteTxRx(port, IDS[0], MODEL_NUMBER, 1)
check("a read-only item is refused with an access error",
      result == COMM_SUCCESS and error == ACCESS_ERROR, packets.getRxPacketError(error))

for dxl in IDS:
    result, error = packets.write1ByteTxRx(port, dxl, TORQUE_ENABLE, 1)
    check(f"enables servo {dxl}'s torque", result == COMM_SUCCESS and error == 0,
          packets.getRxPacketError(error))
result, error = packets.write1ByteTxRx(port, IDS[0], OPERATING_MODE, 3)
check("EEPROM is locked while the torque is on", error == ACCESS_ERROR,
      packets.getRxPacketError(error))

goal = 512
result, error = packets.write4ByteTxRx(port, IDS[0], GOAL_POSITION, goal)
check("writes a goal position", result == COMM_SUCCESS and error == 0)
time.sleep(0.6)
position, result, error = packets.read4ByteTxRx(port, IDS[0], PRESENT_POSITION)
check("the servo goes to its goal", abs(signed(position) - goal) <= 2, f"{signed(position)}")

result, error = packets.write4ByteTxRx(port, IDS[0], GOAL_POSITION, (-300) & 0xFFFFFFFF)
time.sleep(0.2)
position, _, _ = packets.read4ByteTxRx(port, IDS[0], PRESENT_POSITION)
check("a goal beyond the position limits is refused and not followed",
      result == COMM_SUCCESS and error != 0 and abs(signed(position) - goal) <= 2,
      f"{packets.getRxPacketError(error)}, at {signed(position)}")

writer = GroupSyncWrite(port, packets, GOAL_POSITION, 4)
# Within the position limits (0..4095 in position mode): a real servo refuses others.
goals = {dxl: 1024 + 100 * i for i, dxl in enumerate(IDS)}
for dxl, g in goals.items():
    check(f"queues servo {dxl}'s goal", writer.addParam(dxl, (g & 0xFFFFFFFF).to_bytes(4, "little")))
check("sync-writes the goals", writer.txPacket() == COMM_SUCCESS)
time.sleep(0.8)

reader = GroupSyncRead(port, packets, PRESENT_POSITION, 4)
for dxl in IDS:
    check(f"adds servo {dxl} to a sync read", reader.addParam(dxl))
result = reader.txRxPacket()
check("sync-reads every servo", result == COMM_SUCCESS, packets.getTxRxResult(result))
for dxl, g in goals.items():
    available = reader.isAvailable(dxl, PRESENT_POSITION, 4)
    position = signed(reader.getData(dxl, PRESENT_POSITION, 4)) if available else None
    check(f"servo {dxl} went to its sync-written goal",
          available and abs(position - g) <= 2, f"{position} for {g}")

result, error = packets.reboot(port, IDS[-1])
check("reboots a servo", result == COMM_SUCCESS and error == 0, packets.getTxRxResult(result))
torque, result, error = packets.read1ByteTxRx(port, IDS[-1], TORQUE_ENABLE)
check("a rebooted servo's torque is off", result == COMM_SUCCESS and torque == 0, f"{torque}")

port.closePort()
print("the SDK drove the simulated bus")
