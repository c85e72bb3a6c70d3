use std::collections::HashMap;
use nalgebra::*;
use vader_core::robot::*;
use vader_core::collision::CollisionWorld;
fn main() {
    let rig = Rig::load("assets/rig.toml").unwrap();
    let world = CollisionWorld::new(&rig);
    let targets = [(0.9577510090958443, 0.45053621983601533, 0.21078662984735724), (0.8385540842520751, 0.39455028967604666, 0.20923172669903817), (0.8539056874230077, 0.04048338108453553, 0.20196040582657698)];
    for (x,y,z) in targets {
        let idx = if y < 0.26 {0} else {1};
        let arm = &rig.arms[idx];
        let mut counts: HashMap<String, usize> = HashMap::new();
        for tilt_dir in [0.0, 1.57, 3.14, 4.71] {
            let t = 0.5f64;
            let axis = Vector3::new(t.cos(), t.sin()*f64::cos(tilt_dir), t.sin()*f64::sin(tilt_dir));
            let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap();
            let target = Isometry3::from_parts(Translation3::new(x,y,z), rot);
            let o = IkOptions { time_budget: None, ..Default::default() };
            let mut qs = rig.homes();
            let _ = arm.solve_ik(&IkTarget::Pose(target), &arm.home, &o, |q| { qs[idx] = *q; let c = world.contacts(&qs); for k in &c { *counts.entry(format!("{} - {}", k.a, k.b)).or_default() += 1; } c.is_empty() });
        }
        println!("{x:.2} {y:.2} {z:.2}: {counts:?}");
    }
}
