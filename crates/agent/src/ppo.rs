//! PPO with GAE for the recurrent SemanticNav policy, in one place, CleanRL-style: collect a
//! rollout of `rollout` steps from every environment, compute advantages, then `epochs` passes of
//! `minibatches` updates, each re-running its environments' sequences through the LSTM from the
//! rollout's first state.
//!
//! Defaults are the ZSON paper's table (Adam lr 2.25e-4, eps 1e-5, weight decay 1e-6, clip 0.2,
//! 2 epochs, 2 mini-batches, rollout 64, γ 0.99, τ 0.95, value coefficient 0.5, max gradient
//! norm 0.2); the paper leaves the entropy coefficient out of its table, and zson takes
//! Habitat's ImageNav default, 0.01.
//!
//! Everything random in an update (action sampling, augmentation, mini-batch order) draws from a
//! generator seeded by the run's seed and the update's index, so an update's randomness does not
//! depend on what came before it: a run resumed from a checkpoint repeats the uninterrupted run.

use std::collections::VecDeque;

use tch::{Device, Kind, Tensor, nn};
use zson_sim::motion::Action;
use zson_sim::rng::{Rng, seed_for};

use crate::adam::{Adam, AdamConfig};
use crate::augment::Augment;
use crate::policy::sample_index;
use crate::segments;
use crate::semnav::{START_TOKEN, SemNavNet, frames_tensor};
use crate::vecenv::{VecEnv, VecEnvError};

/// The actor's initial STOP bias for a fresh network: STOP starts at about 1.6% (e^-3 against
/// three zero logits) instead of 25%; see [`SemNavNet::set_action_bias`].
pub const STOP_BIAS: f64 = -3.0;

/// PPO's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PpoConfig {
    /// Steps collected from each environment per update.
    pub rollout: usize,
    /// Passes over a rollout.
    pub epochs: usize,
    /// Mini-batches a pass is split into (by environment, keeping sequences whole).
    pub minibatches: usize,
    /// Discount γ.
    pub gamma: f32,
    /// GAE's τ (λ).
    pub tau: f32,
    /// PPO's ratio clip (also the value clip, as Habitat's PPO).
    pub clip: f64,
    /// Value-loss coefficient.
    pub value_coef: f64,
    /// Entropy coefficient.
    pub entropy_coef: f64,
    /// Global gradient-norm limit.
    pub max_grad_norm: f64,
    /// The optimizer.
    pub adam: AdamConfig,
    /// Observation augmentation (None: off).
    pub augment: Option<Augment>,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            rollout: 64,
            epochs: 2,
            minibatches: 2,
            gamma: 0.99,
            tau: 0.95,
            clip: 0.2,
            value_coef: 0.5,
            entropy_coef: 0.01,
            max_grad_norm: 0.2,
            adam: AdamConfig {
                lr: 2.25e-4,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-5,
                weight_decay: 1e-6,
            },
            augment: Some(Augment::default()),
        }
    }
}

/// Generalised advantage estimation over `[T][N]` arrays (time-major): `done[t][i]` is true when
/// environment `i`'s episode ended with step `t` (so step `t + 1` belongs to a new episode).
/// Returns advantages and returns (advantage + value).
pub fn gae(
    rewards: &[Vec<f32>],
    values: &[Vec<f32>],
    dones: &[Vec<bool>],
    next_value: &[f32],
    gamma: f32,
    tau: f32,
) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let t_len = rewards.len();
    let n = next_value.len();
    let mut adv = vec![vec![0f32; n]; t_len];
    let mut last = vec![0f32; n];
    for t in (0..t_len).rev() {
        for i in 0..n {
            let not_done = if dones[t][i] { 0.0 } else { 1.0 };
            let next = if t + 1 < t_len {
                values[t + 1][i]
            } else {
                next_value[i]
            };
            let delta = rewards[t][i] + gamma * next * not_done - values[t][i];
            last[i] = delta + gamma * tau * not_done * last[i];
            adv[t][i] = last[i];
        }
    }
    let ret = adv
        .iter()
        .zip(values)
        .map(|(a, v)| a.iter().zip(v).map(|(a, v)| a + v).collect())
        .collect();
    (adv, ret)
}

/// One rollout's data, time-major.
struct Rollout {
    obs: Vec<Tensor>,
    goal: Vec<Tensor>,
    obs_emb: Vec<Tensor>,
    prev: Vec<Tensor>,
    start_flags: Vec<Vec<bool>>,
    actions: Vec<Vec<i64>>,
    logp: Vec<Vec<f32>>,
    values: Vec<Vec<f32>>,
    rewards: Vec<Vec<f32>>,
    dones: Vec<Vec<bool>>,
    state0: (Tensor, Tensor),
}

/// What an update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// Update index (from 1).
    pub update: u64,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Mean return of the last 100 finished episodes.
    pub mean_return: f32,
    /// Success rate of the last 100 finished episodes.
    pub success: f32,
    /// Mean SPL of the last 100 finished episodes.
    pub spl: f32,
    /// Mean length of the last 100 finished episodes.
    pub episode_length: f32,
    /// Episodes finished so far.
    pub episodes: u64,
    /// Policy (surrogate) loss.
    pub policy_loss: f32,
    /// Value loss.
    pub value_loss: f32,
    /// Mean policy entropy.
    pub entropy: f32,
    /// Approximate KL between the rollout's and the updated policy.
    pub approx_kl: f32,
    /// Fraction of samples whose ratio was clipped.
    pub clip_fraction: f32,
    /// Gradient norm before clipping (mean over the update's steps).
    pub grad_norm: f32,
    /// Mean reward per step in the rollout.
    pub step_reward: f32,
}

/// The training state: network, optimizer, environments and recurrent state.
pub struct Ppo {
    /// Settings.
    pub config: PpoConfig,
    /// The network.
    pub net: SemNavNet,
    /// Its variables.
    pub vs: nn::VarStore,
    /// The optimizer.
    pub opt: Adam,
    /// The environments.
    pub envs: VecEnv,
    /// Updates done.
    pub updates: u64,
    /// Environment steps done.
    pub env_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
    /// Imitation instead of PPO: the environments follow the shortest-path oracle and the
    /// policy learns its actions by cross-entropy (behaviour cloning, PIRLNav's first stage),
    /// the critic its returns as in PPO.
    pub imitation: bool,
    /// Critic warm-up (PIRLNav's, between imitation and RL): the policy acts, only the critic's
    /// head learns (the value loss alone, every other gradient cleared), so that PPO's first
    /// advantages come from the policy's own values, not the oracle's.
    pub critic_only: bool,
    /// Passes over a rollout during imitation (supervised data bears more reuse than PPO's).
    pub imitation_epochs: usize,
    /// DAgger's β during imitation: the share of steps on which the environments follow the
    /// oracle; on the others they follow the policy, still labelled with the oracle's action,
    /// so that the policy learns what to do in the states it reaches itself (1: pure cloning).
    pub dagger_beta: f32,
    seed: u64,
    device: Device,
    state: (Tensor, Tensor),
    prev: Vec<i64>,
    starts: Vec<bool>,
    running_return: Vec<f32>,
    running_length: Vec<u32>,
    recent: VecDeque<(f32, bool, f32, u32)>,
}

/// Finished episodes the running statistics average over.
const RECENT: usize = 100;

fn rows_tensor(rows: &[&[f32]], width: i64, device: Device) -> Tensor {
    let mut v = Vec::with_capacity(rows.len() * width as usize);
    for r in rows {
        if r.len() as i64 == width {
            v.extend_from_slice(r);
        } else {
            v.extend(std::iter::repeat_n(0.0, width as usize));
        }
    }
    Tensor::from_slice(&v)
        .view([rows.len() as i64, width])
        .to_device(device)
}

impl Ppo {
    /// A trainer for `net` (its variables in `vs`) on `envs`.
    pub fn new(
        config: PpoConfig,
        net: SemNavNet,
        vs: nn::VarStore,
        envs: VecEnv,
        seed: u64,
    ) -> Self {
        let device = vs.device();
        let opt = Adam::new(&vs, config.adam);
        let n = envs.len();
        let state = {
            let s = net.zero_state(n as i64);
            (s.0.0, s.0.1)
        };
        Self {
            config,
            net,
            vs,
            opt,
            envs,
            updates: 0,
            env_steps: 0,
            episodes: 0,
            imitation: false,
            critic_only: false,
            imitation_epochs: config.epochs,
            dagger_beta: 1.0,
            seed,
            device,
            state,
            prev: vec![START_TOKEN; n],
            starts: vec![true; n],
            running_return: vec![0.0; n],
            running_length: vec![0; n],
            recent: VecDeque::new(),
        }
    }

    /// Ends every running episode and starts fresh ones (a checkpoint boundary).
    pub fn restart_episodes(&mut self) -> Result<(), VecEnvError> {
        self.envs.restart()?;
        let n = self.envs.len();
        let s = self.net.zero_state(n as i64);
        self.state = (s.0.0, s.0.1);
        self.prev = vec![START_TOKEN; n];
        self.starts = vec![true; n];
        self.running_return = vec![0.0; n];
        self.running_length = vec![0; n];
        Ok(())
    }

    /// Restores the counters and running statistics of a checkpoint.
    pub fn set_progress(
        &mut self,
        updates: u64,
        env_steps: u64,
        episodes: u64,
        recent: Vec<(f32, bool, f32, u32)>,
    ) {
        self.updates = updates;
        self.env_steps = env_steps;
        self.episodes = episodes;
        self.recent = recent.into_iter().collect();
    }

    /// The last finished episodes (return, success, SPL, length), for a checkpoint.
    pub fn recent(&self) -> Vec<(f32, bool, f32, u32)> {
        self.recent.iter().copied().collect()
    }

    fn inputs(&self, aug: Option<&mut Rng>) -> (Tensor, Tensor, Option<Tensor>) {
        let c = &self.net.config;
        let x = frames_tensor(&self.envs.frames(), c.image_size, self.device);
        let x = match (self.config.augment, aug) {
            (Some(a), Some(rng)) => a.apply(&x, rng),
            _ => x,
        };
        let goal = rows_tensor(&self.envs.goals(), c.goal_dim, self.device);
        let emb = c
            .obs_embedding
            .then(|| rows_tensor(&self.envs.obs_embeddings(), c.obs_width(), self.device));
        (x, goal, emb)
    }

    fn collect(&mut self, rng: &mut Rng) -> Result<(Rollout, Vec<f32>), VecEnvError> {
        let n = self.envs.len();
        let t_len = self.config.rollout;
        let mut r = Rollout {
            obs: Vec::with_capacity(t_len),
            goal: Vec::with_capacity(t_len),
            obs_emb: Vec::with_capacity(t_len),
            prev: Vec::with_capacity(t_len),
            start_flags: Vec::with_capacity(t_len),
            actions: Vec::with_capacity(t_len),
            logp: Vec::with_capacity(t_len),
            values: Vec::with_capacity(t_len),
            rewards: Vec::with_capacity(t_len),
            dones: Vec::with_capacity(t_len),
            state0: (self.state.0.shallow_clone(), self.state.1.shallow_clone()),
        };
        for _ in 0..t_len {
            let (x, goal, emb) = self.inputs(Some(rng));
            let prev = Tensor::from_slice(&self.prev).to_device(self.device);
            let state = nn::LSTMState((self.state.0.shallow_clone(), self.state.1.shallow_clone()));
            let out = tch::no_grad(|| self.net.step(&x, &goal, &prev, emb.as_ref(), &state));
            let logp_all = out
                .logits
                .log_softmax(-1, Kind::Float)
                .to_device(Device::Cpu);
            let logp_v: Vec<f32> = Vec::try_from(logp_all.flatten(0, -1)).unwrap_or_default();
            let values: Vec<f32> =
                Vec::try_from(out.value.to_device(Device::Cpu)).unwrap_or_default();
            let mut actions = Vec::with_capacity(n);
            let mut taken = Vec::with_capacity(n);
            let mut logp = Vec::with_capacity(n);
            let teacher = self.imitation.then(|| self.envs.oracle_actions());
            for i in 0..n {
                let row = &logp_v[i * 4..i * 4 + 4];
                let u = rng.f32();
                if let Some(t) = &teacher {
                    // The label is the oracle's; what the environment does is the oracle's on a
                    // β share of steps and the policy's otherwise (DAgger).
                    let k = t[i].id() as usize;
                    actions.push(k as i64);
                    logp.push(row[k]);
                    // No draw at β = 1, so pure cloning keeps the random stream it had before
                    // DAgger existed (and its runs repeat).
                    let follow_oracle = self.dagger_beta >= 1.0 || rng.f32() < self.dagger_beta;
                    taken.push(if follow_oracle {
                        k as i64
                    } else {
                        sample_index(row.iter().map(|l| l.exp()), u) as i64
                    });
                    continue;
                }
                let pick = sample_index(row.iter().map(|l| l.exp()), u);
                actions.push(pick as i64);
                taken.push(pick as i64);
                logp.push(row[pick]);
            }
            let acts: Vec<Action> = taken
                .iter()
                .map(|&a| Action::from_id(a as u8).unwrap_or(Action::Stop))
                .collect();
            r.obs.push(x);
            r.goal.push(goal);
            if let Some(e) = emb {
                r.obs_emb.push(e);
            }
            r.prev.push(prev);
            r.start_flags.push(self.starts.clone());
            let ts = self.envs.step(&acts)?;
            self.env_steps += n as u64;
            let mut keep = vec![1f32; n];
            let mut rewards = Vec::with_capacity(n);
            let mut dones = Vec::with_capacity(n);
            for (i, t) in ts.iter().enumerate() {
                rewards.push(t.reward);
                dones.push(t.done);
                self.running_return[i] += t.reward;
                self.running_length[i] += 1;
                self.starts[i] = t.done;
                if t.done {
                    keep[i] = 0.0;
                    self.prev[i] = START_TOKEN;
                    self.episodes += 1;
                    self.recent.push_back((
                        self.running_return[i],
                        t.success,
                        t.spl,
                        self.running_length[i],
                    ));
                    if self.recent.len() > RECENT {
                        self.recent.pop_front();
                    }
                    self.running_return[i] = 0.0;
                    self.running_length[i] = 0;
                } else {
                    self.prev[i] = taken[i];
                }
            }
            let keep = Tensor::from_slice(&keep)
                .to_device(self.device)
                .view([1, n as i64, 1]);
            let (h, c) = out.state.0;
            self.state = (h * &keep, c * &keep);
            r.actions.push(actions);
            r.logp.push(logp);
            r.values.push(values);
            r.rewards.push(rewards);
            r.dones.push(dones);
        }
        let (x, goal, emb) = self.inputs(None);
        let prev = Tensor::from_slice(&self.prev).to_device(self.device);
        let state = nn::LSTMState((self.state.0.shallow_clone(), self.state.1.shallow_clone()));
        let next = tch::no_grad(|| self.net.step(&x, &goal, &prev, emb.as_ref(), &state));
        let next_value: Vec<f32> =
            Vec::try_from(next.value.to_device(Device::Cpu)).unwrap_or_default();
        Ok((r, next_value))
    }

    /// Collects one rollout and updates the network on it.
    pub fn update(&mut self) -> Result<UpdateStats, VecEnvError> {
        let u = self.updates + 1;
        let mut rng = Rng::new(seed_for(self.seed, &format!("update/{u}")));
        let (r, next_value) = self.collect(&mut rng)?;
        let c = self.config;
        let (adv, ret) = gae(&r.rewards, &r.values, &r.dones, &next_value, c.gamma, c.tau);
        let d = self.device;
        let t_len = r.obs.len() as i64;
        let n = self.envs.len() as i64;
        let flat = |rows: &[Vec<f32>]| {
            let v: Vec<f32> = rows.iter().flatten().copied().collect();
            Tensor::from_slice(&v).view([t_len, n]).to_device(d)
        };
        let adv_t = flat(&adv);
        let ret_t = flat(&ret);
        let old_v = flat(&r.values);
        let old_logp = flat(&r.logp);
        let acts: Vec<i64> = r.actions.iter().flatten().copied().collect();
        let acts = Tensor::from_slice(&acts).view([t_len, n]).to_device(d);
        let obs = Tensor::stack(&r.obs, 0);
        let goal = Tensor::stack(&r.goal, 0);
        let emb = (!r.obs_emb.is_empty()).then(|| Tensor::stack(&r.obs_emb, 0));
        let prev = Tensor::stack(&r.prev, 0);

        let mut sums = [0f64; 6];
        let mut count = 0f64;
        let mb_envs = (n as usize).div_ceil(c.minibatches.max(1));
        let epochs = if self.imitation {
            self.imitation_epochs
        } else {
            c.epochs
        };
        for _ in 0..epochs {
            let mut order: Vec<i64> = (0..n).collect();
            rng.shuffle(&mut order);
            for chunk in order.chunks(mb_envs) {
                let idx = Tensor::from_slice(chunk).to_device(d);
                let m = chunk.len() as i64;
                let pick = |t: &Tensor| t.index_select(1, &idx);
                let fl = |t: Tensor| t.flatten(0, 1);
                let obs_mb = fl(pick(&obs));
                let goal_mb = fl(pick(&goal));
                let emb_mb = emb.as_ref().map(|e| fl(pick(e)));
                let prev_mb = fl(pick(&prev));
                let feats = self
                    .net
                    .features(&obs_mb, &goal_mb, &prev_mb, emb_mb.as_ref())
                    .view([t_len, m, -1]);
                let flags: Vec<Vec<bool>> = r
                    .start_flags
                    .iter()
                    .map(|row| chunk.iter().map(|&i| row[i as usize]).collect())
                    .collect();
                let state = nn::LSTMState((
                    r.state0.0.index_select(1, &idx),
                    r.state0.1.index_select(1, &idx),
                ));
                let hs = segments::lstm_outputs(&self.net, &feats, &flags, &state);
                let (logits, values) = self.net.heads(&hs);
                let logp_all = logits.log_softmax(-1, Kind::Float);
                let a_mb = fl(pick(&acts));
                let new_logp = logp_all.gather(1, &a_mb.unsqueeze(1), false).squeeze_dim(1);
                let entropy = -(logp_all.exp() * &logp_all).sum_dim_intlist(1, false, Kind::Float);
                let old_logp_mb = fl(pick(&old_logp));
                let a = fl(pick(&adv_t));
                let ret_mb = fl(pick(&ret_t));
                let old_v_mb = fl(pick(&old_v));
                let Objective {
                    policy: pg_loss,
                    value: v_loss,
                    approx_kl,
                    clip_fraction,
                } = objective(
                    &new_logp,
                    &old_logp_mb,
                    &a,
                    &values,
                    &old_v_mb,
                    &ret_mb,
                    c.clip,
                );
                let ent = entropy.mean(Kind::Float);
                let pg_loss = if self.imitation {
                    -new_logp.mean(Kind::Float)
                } else {
                    pg_loss
                };
                let loss = if self.critic_only {
                    &v_loss * c.value_coef
                } else {
                    &pg_loss + &v_loss * c.value_coef - &ent * c.entropy_coef
                };
                self.opt.zero_grad();
                loss.backward();
                if self.critic_only {
                    self.opt.retain_grads(|name| name.starts_with("critic"));
                }
                let norm = self.opt.clip_grad_norm(c.max_grad_norm);
                self.opt.step();
                sums[0] += pg_loss.double_value(&[]);
                sums[1] += v_loss.double_value(&[]);
                sums[2] += ent.double_value(&[]);
                sums[3] += approx_kl;
                sums[4] += clip_fraction;
                sums[5] += norm;
                count += 1.0;
            }
        }
        self.updates = u;
        let k = self.recent.len().max(1) as f32;
        let steps = (t_len * n) as f32;
        Ok(UpdateStats {
            update: u,
            env_steps: self.env_steps,
            mean_return: self.recent.iter().map(|e| e.0).sum::<f32>() / k,
            success: self.recent.iter().filter(|e| e.1).count() as f32 / k,
            spl: self.recent.iter().map(|e| e.2).sum::<f32>() / k,
            episode_length: self.recent.iter().map(|e| e.3 as f32).sum::<f32>() / k,
            episodes: self.episodes,
            policy_loss: (sums[0] / count) as f32,
            value_loss: (sums[1] / count) as f32,
            entropy: (sums[2] / count) as f32,
            approx_kl: (sums[3] / count) as f32,
            clip_fraction: (sums[4] / count) as f32,
            grad_norm: (sums[5] / count) as f32,
            step_reward: r.rewards.iter().flatten().sum::<f32>() / steps,
        })
    }
}

/// PPO's losses on a mini-batch, and how far the policy moved.
pub struct Objective {
    /// The clipped surrogate, to minimise: mean of max(−Â·ρ, −Â·clip(ρ, 1 ± ε)), with Â the
    /// advantages normalised over the mini-batch and ρ the probability ratio new / old.
    pub policy: Tensor,
    /// Half the mean of max((V − R)², (V_clipped − R)²), V_clipped the new value kept within
    /// ε of the old (Habitat's clipped value loss).
    pub value: Tensor,
    /// The KL estimate mean((ρ − 1) − log ρ) (Schulman's k3: non-negative, unbiased).
    pub approx_kl: f64,
    /// The share of samples whose ratio left [1 − ε, 1 + ε].
    pub clip_fraction: f64,
}

/// PPO's objective from the log-probabilities of the actions taken (new and at collection),
/// the advantages, the new and old values and the returns, with clip ε `clip`.
pub fn objective(
    new_logp: &Tensor,
    old_logp: &Tensor,
    advantages: &Tensor,
    values: &Tensor,
    old_values: &Tensor,
    returns: &Tensor,
    clip: f64,
) -> Objective {
    let log_ratio = new_logp - old_logp;
    let ratio = log_ratio.exp();
    let a = (advantages - advantages.mean(Kind::Float)) / (advantages.std(true) + 1e-8);
    let pg1 = -&a * &ratio;
    let pg2 = -&a * ratio.clamp(1.0 - clip, 1.0 + clip);
    let policy = pg1.maximum(&pg2).mean(Kind::Float);
    let v_clipped = old_values + (values - old_values).clamp(-clip, clip);
    let vl1 = (values - returns).square();
    let vl2 = (&v_clipped - returns).square();
    let value = vl1.maximum(&vl2).mean(Kind::Float) * 0.5;
    let (approx_kl, clip_fraction) = tch::no_grad(|| {
        let kl = ((&ratio - 1.0) - &log_ratio).mean(Kind::Float);
        let cf = (&ratio - 1.0)
            .abs()
            .gt(clip)
            .to_kind(Kind::Float)
            .mean(Kind::Float);
        (kl.double_value(&[]), cf.double_value(&[]))
    });
    Objective {
        policy,
        value,
        approx_kl,
        clip_fraction,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gae_matches_a_hand_computation() {
        // One environment, three steps, the episode ends after the second.
        let rewards = vec![vec![1.0], vec![2.0], vec![3.0]];
        let values = vec![vec![0.5], vec![1.0], vec![1.5]];
        let dones = vec![vec![false], vec![true], vec![false]];
        let (g, l) = (0.9f32, 0.8f32);
        let (adv, ret) = gae(&rewards, &values, &dones, &[2.0], g, l);
        let d2 = 3.0 + g * 2.0 - 1.5;
        let d1 = 2.0 - 1.0; // terminal: no bootstrap
        let d0 = 1.0 + g * 1.0 - 0.5;
        let a2 = d2;
        let a1 = d1;
        let a0 = d0 + g * l * a1;
        for (got, want) in [(adv[0][0], a0), (adv[1][0], a1), (adv[2][0], a2)] {
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!((ret[0][0] - (a0 + 0.5)).abs() < 1e-6);
    }

    fn t(v: &[f32]) -> Tensor {
        Tensor::from_slice(v)
    }

    fn scalar(t: &Tensor) -> f64 {
        t.double_value(&[])
    }

    #[test]
    fn objective_matches_a_hand_computation() {
        // Four samples collected under a uniform policy over 4 actions (old p = 1/4); the new
        // policy gives the actions taken p = 1/2, 1/4, 1/8, 3/8: ratios ρ = 2, 1, 1/2, 3/2.
        let old = t(&[0.25f32.ln(); 4]);
        let new = t(&[0.5f32.ln(), 0.25f32.ln(), 0.125f32.ln(), 0.375f32.ln()]);
        // Advantages 1, −1, 1, −1: mean 0, sample std √(4/3), so Â = ±√3/2.
        let adv = t(&[1.0, -1.0, 1.0, -1.0]);
        // Values: new, old (at collection) and returns.
        let v = t(&[1.0, 0.0, 2.0, 0.5]);
        let v_old = t(&[0.5, 0.0, 1.0, 0.5]);
        let ret = t(&[2.0, 1.0, 1.5, 0.0]);
        let o = objective(&new, &old, &adv, &v, &v_old, &ret, 0.2);
        // max(−Âρ, −Â·clip(ρ, 0.8, 1.2)) per sample, with h = √3/2:
        //   ρ=2,   Â=+h: max(−2h, −1.2h) = −1.2h (clipped: no credit beyond 1 + ε)
        //   ρ=1,   Â=−h: h
        //   ρ=1/2, Â=+h: max(−0.5h, −0.8h) = −0.5h (unclipped: the pessimistic side)
        //   ρ=3/2, Â=−h: max(1.5h, 1.2h) = 1.5h
        // mean = h·(−1.2 + 1 − 0.5 + 1.5)/4 = 0.2h.
        let h = 3f64.sqrt() / 2.0;
        assert!(
            (scalar(&o.policy) - 0.2 * h).abs() < 1e-6,
            "{}",
            scalar(&o.policy)
        );
        // Values kept within 0.2 of the old: 0.7, 0.0, 1.2, 0.5. Squared errors, new and
        // clipped: (1, 1.69), (1, 1), (0.25, 0.09), (0.25, 0.25); the larger of each sums to
        // 3.19, half the mean is 0.39875.
        assert!(
            (scalar(&o.value) - 0.39875).abs() < 1e-6,
            "{}",
            scalar(&o.value)
        );
        // k3: (ρ − 1) − ln ρ = 1 − ln 2, 0, ln 2 − 1/2, 1/2 − ln 3/2.
        let ln2 = 2f64.ln();
        let kl = ((1.0 - ln2) + (ln2 - 0.5) + (0.5 - 1.5f64.ln())) / 4.0;
        assert!((o.approx_kl - kl).abs() < 1e-6, "{} vs {kl}", o.approx_kl);
        // |ρ − 1| > 0.2 for ρ = 2, 1/2, 3/2.
        assert_eq!(o.clip_fraction, 0.75);
    }

    #[test]
    fn one_update_moves_the_policy_towards_the_advantage_and_clipping_stops_it() {
        // A one-state policy over 4 actions, uniform at first: logits 0. Two samples, action 0
        // with advantage +1 and action 1 with −1 (normalised: ±1/√2), collected by this policy.
        let logits = Tensor::zeros([4], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let acts = Tensor::from_slice(&[0i64, 1]);
        let logp = |l: &Tensor| l.log_softmax(-1, Kind::Float).index_select(0, &acts);
        let old = t(&[0.25f32.ln(); 2]);
        let adv = t(&[1.0, -1.0]);
        let zeros = t(&[0.0, 0.0]);
        let o = objective(&logp(&logits), &old, &adv, &zeros, &zeros, &zeros, 0.2);
        o.policy.backward();
        // At ρ = 1, ∂ρ_a/∂logits = e_a − p, so the loss −(Â₀ρ₀ + Â₁ρ₁)/2 has the gradient
        // −(e₀ − e₁)/(2√2) = (−0.35355, 0.35355, 0, 0).
        let g: Vec<f32> = Vec::try_from(logits.grad()).unwrap();
        let k = 1.0 / (2.0 * 2f32.sqrt());
        for (got, want) in g.iter().zip([-k, k, 0.0, 0.0]) {
            assert!((got - want).abs() < 1e-6, "{g:?}");
        }
        // One gradient step of size 1: logits (k, −k, 0, 0), so p₀ = e^k/(e^k + e^−k + 2)
        // = 0.3451 (from 0.25) and p₁ = 0.1702.
        let stepped = tch::no_grad(|| &logits - logits.grad());
        let p: Vec<f32> = Vec::try_from(stepped.softmax(-1, Kind::Float)).unwrap();
        assert!(
            (p[0] - 0.34513).abs() < 1e-4 && (p[1] - 0.17018).abs() < 1e-4,
            "{p:?}"
        );
        // Had action 0 already doubled its probability (collected at p = 1/8: ρ₀ = 2 > 1 + ε),
        // its sample is clipped and gives no gradient: only sample 1's remains,
        // −(Â₁/2)(e₁ − p) = (e₁ − p)/(2√2) = (−k/4, 3k/4, −k/4, −k/4).
        let logits = Tensor::zeros([4], (Kind::Float, Device::Cpu)).set_requires_grad(true);
        let old = t(&[0.125f32.ln(), 0.25f32.ln()]);
        let o = objective(&logp(&logits), &old, &adv, &zeros, &zeros, &zeros, 0.2);
        o.policy.backward();
        let g: Vec<f32> = Vec::try_from(logits.grad()).unwrap();
        for (got, want) in g.iter().zip([-k / 4.0, 3.0 * k / 4.0, -k / 4.0, -k / 4.0]) {
            assert!((got - want).abs() < 1e-6, "{g:?}");
        }
    }

    #[test]
    fn paper_defaults() {
        let c = PpoConfig::default();
        assert_eq!((c.rollout, c.epochs, c.minibatches), (64, 2, 2));
        assert_eq!((c.gamma, c.tau, c.clip), (0.99, 0.95, 0.2));
        assert_eq!((c.value_coef, c.max_grad_norm), (0.5, 0.2));
        assert_eq!(
            (c.adam.lr, c.adam.eps, c.adam.weight_decay),
            (2.25e-4, 1e-5, 1e-6)
        );
    }
}
