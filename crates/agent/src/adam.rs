//! Adam with L2 weight decay (PyTorch's `torch.optim.Adam`), written out over the var store's
//! tensors so that its moments can be saved with a checkpoint and training resumes exactly
//! (libtorch's optimizer, behind tch, keeps them out of reach).

use tch::{Kind, Tensor, nn};

/// Adam's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
    /// L2 weight decay (added to the gradient, as PyTorch's Adam does).
    pub weight_decay: f64,
}

/// The optimizer: the trainable variables in name order and their moments.
pub struct Adam {
    /// Settings.
    pub config: AdamConfig,
    /// Updates taken.
    pub steps: i64,
    vars: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl Adam {
    /// An optimizer over every trainable variable of `vs`.
    pub fn new(vs: &nn::VarStore, config: AdamConfig) -> Self {
        let mut vars: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let m = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        let v = vars.iter().map(|(_, t)| t.zeros_like()).collect();
        Self {
            config,
            steps: 0,
            vars,
            m,
            v,
        }
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for (_, t) in &mut self.vars {
            let mut g = t.grad();
            if g.defined() {
                let _ = g.zero_();
            }
        }
    }

    /// Scales the gradients so that their global L2 norm is at most `max`; returns the norm
    /// before scaling (PyTorch's `clip_grad_norm_`).
    pub fn clip_grad_norm(&mut self, max: f64) -> f64 {
        tch::no_grad(|| {
            let mut sq = 0.0;
            for (_, t) in &self.vars {
                let g = t.grad();
                if g.defined() {
                    sq += g.pow_tensor_scalar(2).sum(Kind::Double).double_value(&[]);
                }
            }
            let norm = sq.sqrt();
            let scale = max / (norm + 1e-6);
            if scale < 1.0 {
                for (_, t) in &self.vars {
                    let mut g = t.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(scale);
                    }
                }
            }
            norm
        })
    }

    /// Clears the gradients of every variable whose name `keep` refuses (so that the next
    /// [`Adam::step`] moves only the others).
    pub fn retain_grads(&mut self, keep: impl Fn(&str) -> bool) {
        for (name, t) in &mut self.vars {
            let mut g = t.grad();
            if g.defined() && !keep(name) {
                let _ = g.zero_();
            }
        }
    }

    /// One update from the current gradients.
    pub fn step(&mut self) {
        let c = self.config;
        self.steps += 1;
        let bc1 = 1.0 - c.beta1.powi(self.steps as i32);
        let bc2 = 1.0 - c.beta2.powi(self.steps as i32);
        tch::no_grad(|| {
            for ((_, p), (m, v)) in self
                .vars
                .iter_mut()
                .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = if c.weight_decay != 0.0 {
                    &g + &*p * c.weight_decay
                } else {
                    g
                };
                let _ = m.g_mul_scalar_(c.beta1);
                let _ = m.g_add_(&(&g * (1.0 - c.beta1)));
                let _ = v.g_mul_scalar_(c.beta2);
                let _ = v.g_add_(&(&g * &g * (1.0 - c.beta2)));
                let denom = v.sqrt() / bc2.sqrt() + c.eps;
                let _ = p.g_sub_(&(&*m / denom * (c.lr / bc1)));
            }
        });
    }

    /// The moments as named tensors (`m/<var>`, `v/<var>`), for saving.
    pub fn state(&self) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.vars.len());
        for ((name, _), (m, v)) in self.vars.iter().zip(self.m.iter().zip(&self.v)) {
            out.push((format!("m/{name}"), m.shallow_clone()));
            out.push((format!("v/{name}"), v.shallow_clone()));
        }
        out
    }

    /// Restores moments saved by [`Adam::state`] after `steps` updates; names every variable
    /// whose moment is missing or has another shape.
    pub fn load_state(
        &mut self,
        named: &[(String, Tensor)],
        steps: i64,
    ) -> Result<(), AdamStateError> {
        let find = |key: &str| named.iter().find(|(n, _)| n == key).map(|(_, t)| t);
        let mut bad = Vec::new();
        tch::no_grad(|| {
            for ((name, p), (m, v)) in self
                .vars
                .iter()
                .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            {
                match (find(&format!("m/{name}")), find(&format!("v/{name}"))) {
                    (Some(sm), Some(sv)) if sm.size() == p.size() && sv.size() == p.size() => {
                        m.copy_(sm);
                        v.copy_(sv);
                    }
                    _ => bad.push(name.clone()),
                }
            }
        });
        if !bad.is_empty() {
            return Err(AdamStateError { variables: bad });
        }
        self.steps = steps;
        Ok(())
    }
}

/// Saved optimizer state that does not fit the network.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("optimizer state lacks or mis-shapes {} variable(s): {}", .variables.len(), .variables.join(", "))]
pub struct AdamStateError {
    /// The variables whose moments are missing or have another shape.
    pub variables: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn matches_pytorchs_adam_update_by_hand() {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs
            .root()
            .var_copy("w", &Tensor::from_slice(&[1.0f32, -2.0]));
        let cfg = AdamConfig {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
        };
        let mut opt = Adam::new(&vs, cfg);
        // loss = sum(w²): gradient 2w. The first Adam step moves each weight by lr·sign(g).
        opt.zero_grad();
        (&w * &w).sum(Kind::Float).backward();
        opt.step();
        let got: Vec<f32> = Vec::try_from(&w).unwrap();
        assert!(
            (got[0] - 0.9).abs() < 1e-5 && (got[1] + 1.9).abs() < 1e-5,
            "{got:?}"
        );
    }

    #[test]
    fn clipping_bounds_the_global_norm_and_state_round_trips() {
        let vs = nn::VarStore::new(Device::Cpu);
        let w = vs.root().var_copy("w", &Tensor::from_slice(&[3.0f32, 4.0]));
        let cfg = AdamConfig {
            lr: 0.01,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
            weight_decay: 1e-6,
        };
        let mut opt = Adam::new(&vs, cfg);
        opt.zero_grad();
        (&w * 1.0).sum(Kind::Float).backward();
        (&w * &w).sum(Kind::Float).backward();
        // Gradient 1 + 2w = [7, 9]: norm √130.
        let norm = opt.clip_grad_norm(0.2);
        assert!((norm - 130f64.sqrt()).abs() < 1e-4, "{norm}");
        let g = w.grad();
        let n = g
            .pow_tensor_scalar(2)
            .sum(Kind::Double)
            .sqrt()
            .double_value(&[]);
        assert!((n - 0.2).abs() < 1e-4, "{n}");
        opt.step();
        let saved = opt.state();
        let mut other = Adam::new(&vs, cfg);
        other.load_state(&saved, opt.steps).unwrap();
        assert_eq!(other.steps, 1);
        assert!(other.state()[0].1.equal(&saved[0].1));
        let err = other.load_state(&saved[..1], 1).unwrap_err();
        assert!(err.variables.contains(&"w".to_string()), "{err}");
        assert!(
            err.to_string()
                .starts_with("optimizer state lacks or mis-shapes"),
            "{err}"
        );
    }

    #[test]
    fn retained_gradients_alone_move() {
        let vs = nn::VarStore::new(Device::Cpu);
        let a = vs.root().var_copy("critic", &Tensor::from_slice(&[1.0f32]));
        let b = vs.root().var_copy("actor", &Tensor::from_slice(&[1.0f32]));
        let mut opt = Adam::new(
            &vs,
            AdamConfig {
                lr: 0.1,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
                weight_decay: 0.0,
            },
        );
        opt.zero_grad();
        (&a * &b).sum(Kind::Float).backward();
        opt.retain_grads(|n| n.starts_with("critic"));
        opt.step();
        assert!((a.double_value(&[0]) - 0.9).abs() < 1e-6);
        assert_eq!(b.double_value(&[0]), 1.0);
    }
}
