//! Synthetic articulated characters with known answers: the workhorse of the test
//! suite and the embedded default of the demo.
//!
//! A character is a welded, watertight tube skeleton (a chain, a branching star, a
//! biped-like tree) with a known part per triangle, skinned with smooth weights near
//! the joints so it is not trivially piecewise rigid. Posing at interpolated joint
//! angles (slerp of each local rotation) gives ground-truth in-betweens.

mod character;
mod png;
mod rng;
mod skeleton;
mod surface;
mod textured;

pub use character::{Character, CharacterParams, JointPose, PoseRange, SMOOTH_SKIN};
pub use rng::SplitMix64;
pub use skeleton::{CharacterKind, Part, Skeleton};
pub use textured::{textured_glb, CHECKER, NODE_TRANSLATION, NODE_TURN_DEGREES};
