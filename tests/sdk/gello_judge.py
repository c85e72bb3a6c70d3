"""ROBOTIS's Dynamixel SDK reads VADER's simulated GELLO leader arm as a GELLO station reads a
real one.

Run by tests/tests/vendor_sdks.rs: `python gello_judge.py DEVICE AMPLITUDE TRIGGER_DEG`, DEVICE
the leader's bus (a `drivers::dynamixel::SimGello`), servos 1-7 the joints and 8 the trigger.
The simulated operator's hand waves joint j as `pi + AMPLITUDE sin(pi t + j)` rad and holds the
trigger at TRIGGER_DEG. Torque stays off on a leader: the hand moves it, and the station only
reads. Each check prints a line; the first that fails ends the run with a status that is not 0.
"""

import math
import sys
import time

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler
from judging import (PRESENT_POSITION, TICKS_PER_RAD, TORQUE_ENABLE, XL330_M288, check,
                     signed)

DEVICE, AMPLITUDE, TRIGGER_DEG = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
JOINTS, TRIGGER = list(range(1, 8)), 8
RATE_HZ, SECONDS = 100, 2.5

port, packets = PortHandler(DEVICE), PacketHandler(2.0)
check("opens the leader's bus", port.openPort() and port.setBaudRate(57600))
found, result = packets.broadcastPing(port)
check("a broadcast ping finds the seven joints and the trigger",
      result == COMM_SUCCESS and sorted(found) == JOINTS + [TRIGGER]
      and all(model == XL330_M288 for model, _ in found.values()), f"{found}")
for dxl in JOINTS + [TRIGGER]:
    torque, result, _ = packets.read1ByteTxRx(port, dxl, TORQUE_ENABLE)
    check(f"servo {dxl}'s torque is off", result == COMM_SUCCESS and torque == 0, f"{torque}")

# The station's loop: one sync read of every servo's position per tick.
reader = GroupSyncRead(port, packets, PRESENT_POSITION, 4)
for dxl in JOINTS + [TRIGGER]:
    check(f"adds servo {dxl} to the sync read", reader.addParam(dxl))
readings, failed = [], 0
began = time.monotonic()
for tick in range(int(RATE_HZ * SECONDS)):
    time.sleep(max(0.0, began + tick / RATE_HZ - time.monotonic()))
    if reader.txRxPacket() != COMM_SUCCESS or not all(
            reader.isAvailable(dxl, PRESENT_POSITION, 4) for dxl in JOINTS + [TRIGGER]):
        failed += 1
        continue
    readings.append([signed(reader.getData(dxl, PRESENT_POSITION, 4)) / TICKS_PER_RAD
                     for dxl in JOINTS + [TRIGGER]])
check(f"{len(readings)} of {int(RATE_HZ * SECONDS)} sync reads answered by every servo",
      failed <= RATE_HZ * SECONDS // 20, f"{failed} failed")

for j, dxl in enumerate(JOINTS):
    seen = [r[j] for r in readings]
    low, high = min(seen), max(seen)
    check(f"joint {dxl} waves about its centre within the hand's amplitude",
          math.pi - AMPLITUDE - 0.01 <= low and high <= math.pi + AMPLITUDE + 0.01
          and high - low > AMPLITUDE, f"{low:.3f} .. {high:.3f} rad")
    steps = [abs(b[j] - a[j]) for a, b in zip(readings, readings[1:])]
    # Within a tick the hand turns a joint at most pi * AMPLITUDE rad/s.
    check(f"joint {dxl} moves smoothly between reads", max(steps) < 0.1,
          f"largest step {max(steps):.3f} rad")
trigger = [math.degrees(r[-1]) for r in readings]
check("the trigger reads where the hand holds it",
      all(abs(t - TRIGGER_DEG) < 0.2 for t in trigger), f"{min(trigger):.2f} .. {max(trigger):.2f}")

port.closePort()
print("the SDK read the simulated leader")
