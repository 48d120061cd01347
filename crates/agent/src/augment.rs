//! Training augmentation of RGB observations, as ZSON's training uses: colour jitter
//! (brightness, contrast, saturation) and random translation (pad by replication, crop back).
//! Parameters come from the caller's seeded generator, so a run is reproducible.

use tch::{Device, Kind, Tensor};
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
    ///
    /// Brightness, then contrast about the mean grey level, then saturation against the grey
    /// image (the grey of the brightened image serves both), each clamped to [0, 1]; then a
    /// shift of up to `shift` pixels with the borders replicated. Written as one pass over each
    /// image: as a chain of tensor ops on a rollout step's small batch it cost more than the
    /// network's convolutions.
    pub fn apply(&self, x: &Tensor, rng: &mut Rng) -> Tensor {
        let size = x.size();
        let (b, h, w) = (size[0] as usize, size[2] as usize, size[3] as usize);
        let mut factor = |n: usize| -> Vec<f32> {
            (0..n)
                .map(|_| rng.range(1.0 - self.jitter, 1.0 + self.jitter))
                .collect()
        };
        let (bright, contrast, sat) = (factor(b), factor(b), factor(b));
        let s = self.shift.max(0) as usize;
        let shifts: Vec<(usize, usize)> = if s > 0 {
            (0..b)
                .map(|_| (rng.below(2 * s + 1), rng.below(2 * s + 1)))
                .collect()
        } else {
            vec![(s, s); b]
        };
        let src = x.to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
        // A contiguous float CPU tensor always converts; an empty vector here would only hide
        // a broken invariant behind a wrong-shaped output.
        let mut v: Vec<f32> =
            Vec::try_from(src.flatten(0, -1)).expect("a contiguous float CPU tensor converts");
        let plane = h * w;
        let mut out = vec![0f32; v.len()];
        let mut grey = vec![0f32; plane];
        for (i, (img, dst)) in v
            .chunks_exact_mut(3 * plane)
            .zip(out.chunks_exact_mut(3 * plane))
            .enumerate()
        {
            for p in img.iter_mut() {
                *p = (*p * bright[i]).clamp(0.0, 1.0);
            }
            let (r, rest) = img.split_at_mut(plane);
            let (g, bl) = rest.split_at_mut(plane);
            for (k, y) in grey.iter_mut().enumerate() {
                *y = r[k] * 0.299 + g[k] * 0.587 + bl[k] * 0.114;
            }
            let mean = grey.iter().sum::<f32>() / plane as f32;
            for channel in [r, g, bl] {
                for (p, &y) in channel.iter_mut().zip(&grey) {
                    let c = ((*p - mean) * contrast[i] + mean).clamp(0.0, 1.0);
                    *p = ((c - y) * sat[i] + y).clamp(0.0, 1.0);
                }
            }
            // The crop of the replication-padded image at (dy, dx).
            let (dy, dx) = shifts[i];
            for c in 0..3 {
                for y in 0..h {
                    let sy = (y + dy).saturating_sub(s).min(h - 1);
                    for xx in 0..w {
                        let sx = (xx + dx).saturating_sub(s).min(w - 1);
                        dst[(c * h + y) * w + xx] = img[(c * h + sy) * w + sx];
                    }
                }
            }
        }
        Tensor::from_slice(&out)
            .view([b as i64, 3, h as i64, w as i64])
            .to_device(x.device())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same augmentation as a chain of tensor ops (what `apply` replaced).
    fn reference(a: &Augment, x: &Tensor, rng: &mut Rng) -> Tensor {
        let size = x.size();
        let (b, h, w) = (size[0], size[2], size[3]);
        let mut factor = |n: i64| -> Tensor {
            let v: Vec<f32> = (0..n)
                .map(|_| rng.range(1.0 - a.jitter, 1.0 + a.jitter))
                .collect();
            Tensor::from_slice(&v).view([n, 1, 1, 1])
        };
        let (bright, contrast, sat) = (factor(b), factor(b), factor(b));
        let x = (x * bright).clamp(0.0, 1.0);
        let grey =
            (x.select(1, 0) * 0.299 + x.select(1, 1) * 0.587 + x.select(1, 2) * 0.114).unsqueeze(1);
        let mean = grey.mean_dim(&[1i64, 2, 3][..], true, Kind::Float);
        let x = ((&x - &mean) * contrast + &mean).clamp(0.0, 1.0);
        let x = ((&x - &grey) * sat + &grey).clamp(0.0, 1.0);
        let s = a.shift;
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

    #[test]
    fn one_pass_is_the_tensor_ops_it_replaced() {
        let x = Tensor::rand([5, 3, 20, 17], (Kind::Float, Device::Cpu));
        for a in [
            Augment::default(),
            Augment {
                jitter: 0.5,
                shift: 7,
            },
        ] {
            let got = a.apply(&x, &mut Rng::new(11));
            let want = reference(&a, &x, &mut Rng::new(11));
            let diff = (&got - &want).abs().max().double_value(&[]);
            assert!(diff < 1e-5, "{a:?}: max difference {diff}");
        }
    }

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
    fn a_shift_moves_the_image_by_the_offset_drawn() {
        let mut moved = 0;
        for seed in 0..8 {
            // A one-hot pixel at (4, 4) of a 9×9 image, shifts of up to 2 pixels.
            let mut v = vec![0f32; 3 * 9 * 9];
            v[4 * 9 + 4] = 1.0;
            let x = Tensor::from_slice(&v).view([1, 3, 9, 9]);
            let a = Augment {
                jitter: 0.0,
                shift: 2,
            };
            let y = a.apply(&x, &mut Rng::new(seed));
            // The draws `apply` makes for one image: three colour factors, then the offset
            // (dy, dx) of the crop of the 2-pixel padded image, so the pixel lands at 6 − d.
            let mut r = Rng::new(seed);
            for _ in 0..3 {
                r.range(1.0, 1.0);
            }
            let (dy, dx) = (r.below(5), r.below(5));
            let out = Vec::<f32>::try_from(y.select(1, 0).flatten(0, -1)).unwrap();
            let lit: Vec<usize> = (0..out.len()).filter(|&k| out[k] > 0.5).collect();
            assert_eq!(
                lit,
                [(6 - dy) * 9 + (6 - dx)],
                "seed {seed}: offset ({dy}, {dx})"
            );
            moved += usize::from((dy, dx) != (2, 2));
        }
        assert!(moved >= 4, "only {moved} of 8 draws moved the image");
    }
}
