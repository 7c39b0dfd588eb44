//! Fixed-point quantities of the protocol and the scaling rule shared by all of them.
//!
//! The vendor SDK scales with a C cast, `(int16_t)(v * 1000)`: it **truncates toward zero**
//! (0.0019 → 1, −0.0019 → −1). We do the same, with two deliberate refinements:
//!
//! - out-of-range inputs **saturate** at the integer range instead of wrapping (a C cast of an
//!   out-of-range float is undefined behaviour and wraps in practice: 40 m/s would become
//!   −25.536 m/s);
//! - a product that lies within [`SNAP_COUNTS`] of an integer is taken as that integer before
//!   truncating. Binary floating point cannot represent most decimals, so `1.001 * 1000.0` is
//!   `1000.9999999999999` and a bare truncation would send 1000; with the snap, any value that is
//!   a whole number of counts (in particular every value [`Milli::to_f64`] returns) scales back
//!   to exactly that number of counts.
//!
//! Non-finite inputs (NaN, ±∞) are rejected with a [`ScaleError`].

use std::fmt;

/// Distance, in counts, within which a scaled value is snapped to the nearest integer before
/// truncation (see the module documentation). 1e-6 counts is 1e-9 physical units for a 0.001
/// scale: far below any meaningful input precision, far above f64 rounding error (≈7e-12 counts
/// at the top of the i16 range).
pub const SNAP_COUNTS: f64 = 1e-6;

/// A physical value could not be scaled to fixed point because it is not finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScaleError {
    /// The quantity that was being scaled (for example `"linear"`).
    pub field: &'static str,
    /// The offending value (NaN or ±∞).
    pub value: f64,
}

impl fmt::Display for ScaleError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "AgileX {}: {} is not a finite number and cannot be scaled to fixed point",
            self.field, self.value
        )
    }
}

impl std::error::Error for ScaleError {}

/// Scales `value` to integer counts: multiply by `counts_per_unit`, snap, truncate toward zero,
/// saturate to `[min, max]`. Returns a whole number as f64 (the caller casts it, losslessly).
fn to_counts(
    field: &'static str,
    value: f64,
    counts_per_unit: f64,
    min: f64,
    max: f64,
) -> Result<f64, ScaleError> {
    if !value.is_finite() {
        return Err(ScaleError { field, value });
    }
    let scaled = value * counts_per_unit;
    let nearest = scaled.round();
    let whole = if (scaled - nearest).abs() <= SNAP_COUNTS {
        nearest
    } else {
        scaled.trunc()
    };
    Ok(whole.clamp(min, max))
}

/// A signed 16-bit quantity in thousandths of its unit: 0.001 m/s, 0.001 rad/s or 0.001 rad,
/// range −32.768 … 32.767. Every `i16` is a valid value.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Milli(i16);

impl Milli {
    /// Zero.
    pub const ZERO: Milli = Milli(0);

    /// Scales a physical value (m/s, rad/s or rad) to thousandths: truncation toward zero,
    /// saturation at ±32.767/−32.768, error if `value` is not finite.
    pub fn from_f64(value: f64) -> Result<Milli, ScaleError> {
        Self::scale("value", value)
    }

    /// Like [`Milli::from_f64`], naming the quantity in the error.
    pub(crate) fn scale(field: &'static str, value: f64) -> Result<Milli, ScaleError> {
        let counts = to_counts(field, value, 1000.0, i16::MIN.into(), i16::MAX.into())?;
        // Lossless: `counts` is a whole number already clamped to the i16 range.
        Ok(Milli(counts as i16))
    }

    /// Wraps a raw count of thousandths as carried on the bus.
    pub const fn from_raw(raw: i16) -> Milli {
        Milli(raw)
    }

    /// The raw count of thousandths as carried on the bus.
    pub const fn raw(self) -> i16 {
        self.0
    }

    /// The physical value (raw / 1000) in the quantity's unit.
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) / 1000.0
    }
}

/// A battery voltage in tenths of a volt, range 0 … 6553.5 V.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Decivolts(u16);

impl Decivolts {
    /// Scales volts to tenths: truncation toward zero, saturation at 0 and 6553.5 V, error if
    /// `volts` is not finite.
    pub fn from_volts(volts: f64) -> Result<Decivolts, ScaleError> {
        let counts = to_counts("battery voltage", volts, 10.0, 0.0, u16::MAX.into())?;
        // Lossless: `counts` is a whole number already clamped to the u16 range.
        Ok(Decivolts(counts as u16))
    }

    /// Wraps a raw count of tenths of a volt as carried on the bus.
    pub const fn from_raw(raw: u16) -> Decivolts {
        Decivolts(raw)
    }

    /// The raw count of tenths of a volt as carried on the bus.
    pub const fn raw(self) -> u16 {
        self.0
    }

    /// The voltage in volts (raw / 10).
    pub fn volts(self) -> f64 {
        f64::from(self.0) / 10.0
    }
}
