//! The integration tests of `ecompass-cli` (most run the built binary), one module per part,
//! in one test binary.

mod axes;
mod bus_errors;
mod common;
mod e2e;
mod export;
mod location;
mod mag_only;
mod real_data;
mod reliability;
mod reliability2;
mod reliability3;
mod report;
mod runs;
mod shapes;
mod streaming;
mod units;
