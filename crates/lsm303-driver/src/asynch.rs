//! Asynchronous twin of [`Lsm303`](crate::Lsm303) on embedded-hal-async (feature `async`).
//!
//! Same methods, same bus transactions, `async`. The feature is additive: both drivers are
//! usable in one build.

use crate::config::Config;
use crate::shadow::SelfTestBits;
use crate::Chip;

/// Asynchronous LSM303AGR / LSM303DLHC driver. It owns the I2C bus;
/// [`destroy`](Lsm303Async::destroy) gives it back.
#[derive(Debug)]
pub struct Lsm303Async<I2C> {
    pub(crate) i2c: I2C,
    pub(crate) chip: Chip,
    pub(crate) config: Config,
    pub(crate) self_test: SelfTestBits,
}

crate::driver::lsm303_api! {
    ty: Lsm303Async,
    i2c: [embedded_hal_async::i2c::I2c],
    delay: [embedded_hal_async::delay::DelayNs],
    async: [async],
    await: [.await]
}
