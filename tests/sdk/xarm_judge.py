"""UFactory's xArm Python SDK (PyPI xarm-python-sdk) against `vader simulate xarm`.

Run by tests/tests/vendor_sdks.rs with the SDK's virtual environment (.deps/sdk, made by
./setup): `python xarm_judge.py COMMAND_PORT REPORT_PORT`. The SDK dials the controller's fixed
ports (502 for commands, 30003 for the real-time report); this script points those two at the
simulator's ports below the SDK, at the socket, and changes nothing of the SDK itself. Each check
prints a line; the first that fails raises, and the exit status is not 0.
"""

import math
import socket
import sys
import time

from judging import check

COMMAND_PORT, REPORT_PORT = int(sys.argv[1]), int(sys.argv[2])
CONTROLLER_PORTS = {502: COMMAND_PORT, 30003: REPORT_PORT}


class Redirected(socket.socket):
    """A socket whose connections to the controller's ports go to the simulator's."""

    def connect(self, address):
        host, port = address
        super().connect((host, CONTROLLER_PORTS.get(port, port)))


socket.socket = Redirected

from xarm.wrapper import XArmAPI  # noqa: E402 (after the redirection)


def close(a, b, tolerance):
    return len(a) == len(b) and all(abs(x - y) <= tolerance for x, y in zip(a, b))


def settle(arm, seconds=0.3):
    """Lets a few reports arrive."""
    time.sleep(seconds)


# The SDK's own joint-limit check off: a target beyond a limit then reaches the controller, whose
# answer to it is checked below.
arm = XArmAPI("127.0.0.1", report_type="real", is_radian=True, do_not_open=True,
              check_joint_limit=False)
arm.connect()
check("connects and reads the version", arm.connected and arm.version_number >= (1, 8, 0),
      arm.version)
check("reads the serial number", bool(arm.sn), arm.sn)
check("takes the arm for an xArm7", arm.axis == 7, f"axis {arm.axis}")
check("gets the real-time report", arm._arm.reported)

check("enables motion", arm.motion_enable(enable=True) == 0)
check("sets position mode", arm.set_mode(0) == 0)
check("sets the motion state", arm.set_state(0) == 0)
settle(arm)
code, state = arm.get_state()
check("reads a ready state", code == 0 and state in (1, 2), f"code {code} state {state}")
check("the report says the mode", arm.mode == 0, f"mode {arm.mode}")

code, angles = arm.get_servo_angle()
check("reads the joints", code == 0 and len(angles) == 7, f"{code} {angles}")
check("the report's joints are the register's", close(arm.angles, angles, 1e-4),
      f"{arm.angles} vs {angles}")

goal = [0.1, -0.3, 0.0, 0.5, 0.0, 0.8, 0.0]
began = time.monotonic()
code = arm.set_servo_angle(angle=goal, speed=0.6, mvacc=6.0, wait=True)
took = time.monotonic() - began
code_read, reached = arm.get_servo_angle()
check("a joint move waits until the arm is there", code == 0 and close(reached, goal, 1e-3),
      f"code {code} after {took:.2f} s at {reached}")
check("and takes the time a move takes", took > 0.2, f"{took:.2f} s")

code, pose = arm.get_position()
check("reads the tool pose", code == 0 and len(pose) == 6, f"{code} {pose}")
check("the report's pose is the register's", close(arm.position, pose, 1e-2),
      f"{arm.position} vs {pose}")
target = list(pose)
target[1] += 30.0
code = arm.set_position(*target, speed=50, mvacc=500, wait=True)
code_read, moved = arm.get_position()
check("a Cartesian move waits until the tool is there",
      code == 0 and close(moved[:3], target[:3], 0.5), f"code {code}, at {moved}")
check("and keeps the tool's orientation",
      all(abs(math.remainder(a - b, 2 * math.pi)) < 1e-3 for a, b in zip(moved[3:], target[3:])),
      f"{moved[3:]} vs {target[3:]}")

check("sets a TCP offset", arm.set_tcp_offset([0, 0, 100, 0, 0, 0]) == 0)
settle(arm)
code, offset_pose = arm.get_position()
shift = math.dist(offset_pose[:3], moved[:3])
check("the pose moves by the offset", code == 0 and abs(shift - 100.0) < 0.5, f"{shift:.2f} mm")
arm.set_tcp_offset([0, 0, 0, 0, 0, 0])

check("sets servo mode", arm.set_mode(1) == 0 and arm.set_state(0) == 0)
settle(arm, 0.2)
code, start = arm.get_servo_angle()
last = list(start)
for i in range(50):
    last = list(start)
    last[0] = start[0] + 0.002 * (i + 1)
    arm.set_servo_angle_j(last)
    time.sleep(0.01)
settle(arm, 0.3)
code, followed = arm.get_servo_angle()
check("servo mode follows a 100 Hz stream", close(followed, last, 1e-3),
      f"{followed} vs {last}")

beyond = list(last)
beyond[1] = 3.0
arm.set_servo_angle_j(beyond)
settle(arm)
code, (error, warning) = arm.get_err_warn_code()
check("a servo target beyond a limit raises the controller's error 23", error == 23,
      f"error {error} warning {warning}")
check("and the SDK sees it", arm.error_code == 23, f"{arm.error_code}")
check("cleans the error", arm.clean_error() == 0)
code, (error, warning) = arm.get_err_warn_code()
check("the error is gone", error == 0, f"error {error}")
check("motion is enabled again", arm.motion_enable(enable=True) == 0 and arm.set_mode(0) == 0
      and arm.set_state(0) == 0)

settle(arm)
code, pose = arm.get_position()
far = list(pose)
far[0] = 2000.0
arm.set_position(*far, speed=50, mvacc=500, wait=True)
code, (error, warning) = arm.get_err_warn_code()
check("a move out of reach raises warning 14 (no solution)", warning == 14,
      f"error {error} warning {warning}")
check("cleans the warning", arm.clean_warn() == 0 and arm.get_err_warn_code()[1][1] == 0)

arm.disconnect()
check("disconnects", not arm.connected)
print("the SDK drove the simulated controller")
