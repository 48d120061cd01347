//! Training augmentation of RGB observations, as ZSON's training uses: colour jitter
//! (brightness, contrast, saturation) and random translation (pad by replication, crop back).
//! Parameters come from the caller's seeded generator, so a run is reproducible.

use tch::{Kind, Tensor};
use zson_sim::rng::Rng;

/// Augmentation strengths.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Augment {
    /// Brightness, contrast and saturation factors are drawn from `[1 − j, 1 + j]`.
    pub jitter: f32,
    /// Largest shift in pixels, in each direction.
    pub shift: i64,
}

impl Default for Augment {
    /// Jitter 0.3 and a 4-pixel shift (DrQ's and Habitat's RandomShiftsAug pad).
    fn default() -> Self {
        Self {
            jitter: 0.3,
            shift: 4,
        }
    }
}

impl Augment {
    /// Augments a batch `[B, 3, H, W]` in [0, 1]; each image draws its own parameters.
    pub fn apply(&self, x: &Tensor, rng: &mut Rng) -> Tensor {
        let size = x.size();
        let (b, h, w) = (size[0], size[2], size[3]);
        let mut factor = |n: i64| -> Tensor {
            let v: Vec<f32> = (0..n)
                .map(|_| rng.range(1.0 - self.jitter, 1.0 + self.jitter))
                .collect();
            Tensor::from_slice(&v)
                .view([n, 1, 1, 1])
                .to_device(x.device())
        };
        let (bright, contrast, sat) = (factor(b), factor(b), factor(b));
        let x = (x * bright).clamp(0.0, 1.0);
        let grey =
            (x.select(1, 0) * 0.299 + x.select(1, 1) * 0.587 + x.select(1, 2) * 0.114).unsqueeze(1);
        let mean = grey.mean_dim(&[1i64, 2, 3][..], true, Kind::Float);
        let x = ((&x - &mean) * contrast + &mean).clamp(0.0, 1.0);
        let x = ((&x - &grey) * sat + &grey).clamp(0.0, 1.0);
        if self.shift <= 0 {
            return x;
        }
        let s = self.shift;
        let padded = x.replication_pad2d([s, s, s, s]);
        let crops: Vec<Tensor> = (0..b)
            .map(|i| {
                let dy = rng.below(2 * s as usize + 1) as i64;
                let dx = rng.below(2 * s as usize + 1) as i64;
                padded.get(i).narrow(1, dy, h).narrow(2, dx, w)
            })
            .collect();
        Tensor::stack(&crops, 0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn keeps_shape_and_range_and_is_reproducible() {
        let x = Tensor::rand([3, 3, 16, 16], (Kind::Float, Device::Cpu));
        let a = Augment::default();
        let y1 = a.apply(&x, &mut Rng::new(5));
        let y2 = a.apply(&x, &mut Rng::new(5));
        assert_eq!(y1.size(), x.size());
        assert!(y1.equal(&y2));
        assert!(y1.min().double_value(&[]) >= 0.0 && y1.max().double_value(&[]) <= 1.0);
        assert!(
            !y1.allclose(&x, 1e-3, 1e-3, false),
            "augmentation changed nothing"
        );
        let none = Augment {
            jitter: 0.0,
            shift: 0,
        };
        assert!(
            none.apply(&x, &mut Rng::new(1))
                .allclose(&x, 1e-6, 1e-6, false)
        );
    }

    #[test]
    fn a_shift_moves_the_image() {
        // A one-hot image moves by whole pixels and keeps its value.
        let mut v = vec![0f32; 3 * 9 * 9];
        v[4 * 9 + 4] = 1.0;
        let x = Tensor::from_slice(&v).view([1, 3, 9, 9]);
        let a = Augment {
            jitter: 0.0,
            shift: 2,
        };
        let y = a.apply(&x, &mut Rng::new(9));
        assert!((y.select(1, 0).sum(Kind::Float).double_value(&[]) - 1.0).abs() < 1e-6);
    }
}
