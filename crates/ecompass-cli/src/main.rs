//! ecompass-cli placeholder.
fn main() {}
