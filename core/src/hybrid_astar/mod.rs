//! Footprint-aware global planning for car-like and diff-drive robots.

pub mod footprint_check;
pub mod reeds_shepp;

/// Direction of travel along a path.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Driving forward (along the heading).
    Forward,
    /// Driving in reverse.
    Reverse,
}
