//! The integration tests of `ecompass-core`, one module per part, in one test binary (one
//! link instead of seventeen: the suite builds in less than half the time).

mod accel;
mod alignment;
mod attitude;
mod axis_search;
mod calibrator;
mod compass;
mod coverage;
mod ellipsoid;
mod extreme_floats;
mod field_hold;
mod misalignment;
mod model;
mod procrustes;
mod seed;
mod session;
mod still;
mod synth;
mod truth;
