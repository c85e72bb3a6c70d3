//! The control table items used here, as X-series servos (XL330, XM430: GELLO's and the tools')
//! lay them out, and the unit conversions.

use std::f64::consts::PI;

/// Model Number, 2 bytes, read-only.
pub const MODEL_NUMBER: u16 = 0;
/// Firmware Version, 1 byte, read-only.
pub const FIRMWARE_VERSION: u16 = 6;
/// ID, 1 byte, EEPROM.
pub const ID: u16 = 7;
/// Baud Rate code, 1 byte, EEPROM (see [`baud_code`]).
pub const BAUD_RATE: u16 = 8;
/// Operating Mode, 1 byte, EEPROM (see [`POSITION_MODE`], [`CURRENT_POSITION_MODE`]).
pub const OPERATING_MODE: u16 = 11;
/// Current Limit, 2 bytes, EEPROM, units of [`CURRENT_UNIT_MA`].
pub const CURRENT_LIMIT: u16 = 38;
/// Max Position Limit, 4 bytes, EEPROM.
pub const MAX_POSITION_LIMIT: u16 = 48;
/// Min Position Limit, 4 bytes, EEPROM.
pub const MIN_POSITION_LIMIT: u16 = 52;
/// First RAM address: below it, writes need torque off.
pub const RAM_START: u16 = 64;
/// Torque Enable, 1 byte.
pub const TORQUE_ENABLE: u16 = 64;
/// Hardware Error Status, 1 byte, read-only (see `packet::hardware_faults`).
pub const HARDWARE_ERROR_STATUS: u16 = 70;
/// Goal Current, 2 bytes, units of [`CURRENT_UNIT_MA`] (current-based position mode).
pub const GOAL_CURRENT: u16 = 102;
/// Goal Position, 4 bytes, ticks.
pub const GOAL_POSITION: u16 = 116;
/// Moving, 1 byte, read-only.
pub const MOVING: u16 = 122;
/// Present Current, 2 bytes, read-only, signed, units of [`CURRENT_UNIT_MA`].
pub const PRESENT_CURRENT: u16 = 126;
/// Present Velocity, 4 bytes, read-only, units of 0.229 rev/min.
pub const PRESENT_VELOCITY: u16 = 128;
/// Present Position, 4 bytes, read-only, two's complement ticks.
pub const PRESENT_POSITION: u16 = 132;
/// Present Temperature, 1 byte, read-only: the last of the read-only present values.
pub const PRESENT_TEMPERATURE: u16 = 146;
/// One past the last item of the table.
pub const TABLE_SIZE: u16 = 228;

/// The model number of an XL330-M288 (GELLO's joints).
pub const XL330_M288: u16 = 1200;

/// Operating Mode: position control.
pub const POSITION_MODE: u8 = 3;
/// Operating Mode: current-based position control (goes to the goal, pushing with at most the
/// Goal Current: a gripper that stops on the fruit).
pub const CURRENT_POSITION_MODE: u8 = 5;
/// mA of one unit of the current items (X-series: 2.69 mA; the XL330's 1 mA differs, the tools'
/// XM430 use this).
pub const CURRENT_UNIT_MA: f64 = 2.69;

/// Ticks per turn of the position items.
pub const TICKS_PER_TURN: f64 = 4096.0;

/// Radians of a position reading.
pub fn ticks_to_rad(ticks: i32) -> f64 {
    ticks as f64 / 2048.0 * PI
}

/// The position reading nearest an angle, rad.
pub fn rad_to_ticks(rad: f64) -> i32 {
    (rad / PI * 2048.0).round() as i32
}

/// The Baud Rate item's code for a rate, if the servos support it.
pub fn baud_code(baud: u32) -> Option<u8> {
    BAUD_RATES
        .iter()
        .position(|&b| b == baud)
        .map(|code| code as u8)
}

/// The rates of Baud Rate codes 0..=6.
pub const BAUD_RATES: [u32; 7] = [
    9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000,
];

/// Whether an item at `address` of `len` bytes is read-only.
pub fn read_only(address: u16, len: u16) -> bool {
    let end = address + len;
    let overlaps = |a: u16, b: u16| address < b && a < end;
    overlaps(MODEL_NUMBER, ID)
        || overlaps(HARDWARE_ERROR_STATUS, 71)
        || overlaps(MOVING, PRESENT_TEMPERATURE + 2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_convert_as_the_reference_gives() {
        assert_eq!(ticks_to_rad(2048), PI);
        assert_eq!(ticks_to_rad(-1024), -PI / 2.0);
        assert_eq!(rad_to_ticks(PI / 2.0), 1024);
        assert_eq!(baud_code(57_600), Some(1));
        assert_eq!(baud_code(1_000_000), Some(3));
        assert_eq!(baud_code(12_345), None);
    }

    #[test]
    fn read_only_items_are_known() {
        assert!(read_only(PRESENT_POSITION, 4));
        assert!(read_only(MODEL_NUMBER, 2));
        assert!(!read_only(GOAL_POSITION, 4));
        assert!(!read_only(TORQUE_ENABLE, 1));
        // A write that runs from Goal Position into Moving touches a read-only item.
        assert!(read_only(GOAL_POSITION, 8));
    }
}
