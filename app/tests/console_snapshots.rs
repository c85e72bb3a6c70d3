//! Snapshot images of the console's main views, from a scripted, deterministic stream (see
//! `common::script`). A change in how any view draws shows up as a failed comparison
//! (regenerate with UPDATE_SNAPSHOTS=1 after checking the new images).

mod common;

use egui_kittest::kittest::Queryable;
use vader_core::harvest::Phase;

#[test]
fn the_main_views_look_as_recorded() {
    let rig = common::rig();
    let updates = common::script(&rig);
    let (mut h, _sink) = common::offline(&rig, updates, [1400.0, 900.0]);
    h.run_steps(4);
    let m = h.state().model();
    assert_eq!(m.phase.0, Phase::AwaitingApproval);
    assert!(m.plan.is_some() && m.target.is_some());
    // Without a session the approval is offered (the state allows it) but has nowhere to go.
    h.snapshot("console_overview");

    h.get_by_label("Timing").click();
    h.run_steps(3);
    h.snapshot("console_timing");
    h.get_by_label("Log").click();
    h.run_steps(3);
    h.snapshot("console_log");
}
