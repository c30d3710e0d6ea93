//! The integration tests of `lsm303-driver`, one module per part, in one test binary.

mod accel_mode_bits;
mod async_api;
mod bus_errors;
mod common;
mod config;
mod detect_init;
mod read;
mod self_test;
mod sim_model;
