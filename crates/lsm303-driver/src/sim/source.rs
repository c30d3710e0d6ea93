//! Where the model's measurements come from.

/// Supplies the physical quantities the model converts, in the chip's own axes.
pub trait VectorSource {
    /// Next acceleration (specific force) in mg: a chip lying face up reads `[0, 0, 1000]`.
    fn accel_mg(&mut self) -> [f32; 3];
    /// Next magnetic field in nT.
    fn mag_nt(&mut self) -> [f32; 3];
    /// Die temperature in °C (read at each conversion of the sensor that carries it).
    fn temperature_c(&mut self) -> f32 {
        25.0
    }
}

impl<T: VectorSource + ?Sized> VectorSource for &mut T {
    fn accel_mg(&mut self) -> [f32; 3] {
        (**self).accel_mg()
    }
    fn mag_nt(&mut self) -> [f32; 3] {
        (**self).mag_nt()
    }
    fn temperature_c(&mut self) -> f32 {
        (**self).temperature_c()
    }
}

/// The same vectors every time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Constant {
    /// Acceleration in mg.
    pub accel_mg: [f32; 3],
    /// Magnetic field in nT.
    pub mag_nt: [f32; 3],
    /// Temperature in °C.
    pub temperature_c: f32,
}

impl VectorSource for Constant {
    fn accel_mg(&mut self) -> [f32; 3] {
        self.accel_mg
    }
    fn mag_nt(&mut self) -> [f32; 3] {
        self.mag_nt
    }
    fn temperature_c(&mut self) -> f32 {
        self.temperature_c
    }
}

/// A source made of two closures (see [`from_fns`]); temperature 25 °C.
pub struct FnSource<A, M> {
    accel: A,
    mag: M,
}

/// A source calling `accel` for each accelerometer conversion and `mag` for each
/// magnetometer conversion.
pub fn from_fns<A, M>(accel: A, mag: M) -> FnSource<A, M>
where
    A: FnMut() -> [f32; 3],
    M: FnMut() -> [f32; 3],
{
    FnSource { accel, mag }
}

impl<A, M> VectorSource for FnSource<A, M>
where
    A: FnMut() -> [f32; 3],
    M: FnMut() -> [f32; 3],
{
    fn accel_mg(&mut self) -> [f32; 3] {
        (self.accel)()
    }
    fn mag_nt(&mut self) -> [f32; 3] {
        (self.mag)()
    }
}

impl<A, M> core::fmt::Debug for FnSource<A, M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("FnSource")
    }
}
