//! vader-ui: what the operator console shows and how, apart from where its updates come from.
//! The pipeline's [`flow::Update`]s are folded into a [`model::ConsoleModel`]; the panels
//! ([`controls`], [`feeds`], [`side`], [`bottom`]) and the 3D view ([`scene3d`] over
//! [`render`]) draw it and return the operator's [`action::Action`]s. The desktop console (in
//! `vader-app`) feeds it from its session; the web console (`vader-web`) from a WebSocket.

// Library code reports what failed; it does not unwrap (its unit tests may: clippy.toml).
#![warn(clippy::unwrap_used)]

pub mod action;
pub mod bottom;
pub mod controls;
pub mod feeds;
pub mod flow;
pub mod model;
pub mod placed;
pub mod playback;
pub mod remote;
pub mod render;
pub mod scene3d;
pub mod side;
pub mod view;
