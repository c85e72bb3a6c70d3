//! Teleoperation's CPU costs: one follower tick for both arms (filter, alignment, clamps,
//! limits; the collision check is the caller's), and a Dynamixel sync read of eight servos'
//! positions, encoded and its eight replies parsed.

use criterion::{Criterion, criterion_group, criterion_main};
use vader_core::robot::Joints;
use vader_core::teleop::{ArmLimits, Follower, LeaderSample, TeleopOptions};
use vader_drivers::dynamixel::packet::{self, Instruction, Packet, Parsed};

fn follower_tick(c: &mut Criterion) {
    let rig = vader_testkit::rig();
    let homes = rig.homes();
    let mut follower = Follower::new(
        rig.arms.iter().map(ArmLimits::of).collect(),
        TeleopOptions::default(),
    );
    let free = |_: &[Joints]| None;
    let mut now = 0.0;
    c.bench_function("follower tick, two arms", |b| {
        b.iter(|| {
            now += 0.01;
            let sample = LeaderSample {
                seq: (now * 100.0) as u64,
                stamp: now,
                arms: homes.iter().map(|h| (*h).into()).collect(),
                triggers: vec![Some(0.2), None],
            };
            follower.tick(now, Some((&sample, now)), &homes, &free)
        })
    });
}

fn sync_read_packets(c: &mut Criterion) {
    let ids: Vec<u8> = (1..=8).collect();
    let replies: Vec<u8> = ids
        .iter()
        .flat_map(|&id| Packet::status(id, 0, &(id as i32 * 300).to_le_bytes()).encode())
        .collect();
    c.bench_function("sync read of 8 positions: encode + parse replies", |b| {
        b.iter(|| {
            let mut params = vec![132, 0, 4, 0];
            params.extend_from_slice(&ids);
            let request =
                Packet::instruction(packet::BROADCAST, Instruction::SyncRead, params).encode();
            let mut rest = &replies[..];
            let mut positions = 0;
            while let Parsed::Packet(p, used) = packet::parse(rest) {
                positions += p.params.len();
                rest = &rest[used..];
            }
            (request, positions)
        })
    });
}

criterion_group!(benches, follower_tick, sync_read_packets);
criterion_main!(benches);
