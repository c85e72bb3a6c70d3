"""What every judge script shares: one printed line per check, the first failure ending the run
with a status that is not 0, and the Dynamixel control table's addresses (XL330 / X series,
ROBOTIS e-Manual) and units."""

MODEL_NUMBER, OPERATING_MODE, TORQUE_ENABLE = 0, 11, 64
CURRENT_LIMIT, GOAL_CURRENT, GOAL_POSITION = 38, 102, 116
PRESENT_CURRENT, PRESENT_POSITION = 126, 132
POSITION_MODE, CURRENT_POSITION_MODE = 3, 5
XL330_M288 = 1200
ACCESS_ERROR = 7
TICKS_PER_RAD = 2048 / 3.141592653589793


def check(what, ok, detail=""):
    print(("ok   " if ok else "FAIL ") + what + (f": {detail}" if detail else ""), flush=True)
    if not ok:
        raise SystemExit(f"{what} failed {detail}")


def signed(value, size=4):
    """A control-table value of `size` bytes as the servo means it (two's complement)."""
    bits = 8 * size
    return value - (1 << bits) if value >= 1 << (bits - 1) else value
