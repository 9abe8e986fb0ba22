//! The value bounds of docs/protocol.md ("Value bounds"): the largest magnitude a receiver takes
//! per field. Far above anything a world or network produces, far below what overflows a squared
//! error or an Adam moment in f32: observations and rewards of the three worlds are of order 1 to
//! 10, actions are clipped to [-1, 1], thoughts are ReLU outputs of a 256-wide layer, ΔQ is a
//! difference of two Q values, and Adam moves a weight by about the learning rate per update.
//! Decoding already refused non-finite values; these bounds refuse finite extremes, which a
//! hostile or broken peer can send and which would poison training or drive a policy to
//! saturated or non-finite actions.

/// `obs` and `next_obs` of a `Step`.
pub const OBSERVATION: f32 = 1e3;
/// `actions` of a `Step` (actors send the clipped actions the world applied).
pub const ACTION: f32 = 1.0;
/// `rewards` of a `Step`.
pub const REWARD: f32 = 1e3;
/// ΔQ `thoughts`.
pub const THOUGHT: f32 = 1e4;
/// ΔQ `delta_q`.
pub const DELTA_Q: f32 = 1e3;
/// `Weights` tensor data (actors refuse the whole set, naming the tensor).
pub const WEIGHT: f32 = 1e6;

/// The first value outside `±bound` (or not finite), with its index.
pub fn first_outside(values: &[f32], bound: f32) -> Option<(usize, f32)> {
    values
        .iter()
        .position(|v| !v.is_finite() || v.abs() > bound)
        .map(|i| (i, values[i]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bound_itself_is_inside_and_anything_beyond_or_non_finite_is_not() {
        assert_eq!(first_outside(&[0.0, -1.0, 1.0], ACTION), None);
        assert_eq!(first_outside(&[0.0, 1.0001], ACTION), Some((1, 1.0001)));
        let (i, v) = first_outside(&[0.0, f32::NAN], WEIGHT).unwrap();
        assert!(i == 1 && v.is_nan());
        assert_eq!(
            first_outside(&[f32::NEG_INFINITY], WEIGHT).map(|p| p.0),
            Some(0)
        );
    }
}
