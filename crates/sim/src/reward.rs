//! Reward functions: ZSON's for ImageNav training and Habitat's ObjectNav reward for fine-tuning.

/// Which reward an environment pays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RewardKind {
    /// ZSON (ImageNav): r = 5·\[success\] + 5·\[angle success\] − Δdistance_to_goal − Δangle_to_goal
    /// (the angle term only within `angle_radius` of the goal) − 0.01.
    Zson {
        /// Distance within which the angle term applies, metres (the success distance, 1.0).
        angle_radius: f32,
    },
    /// Habitat ObjectNav: r = 2.5·\[success\] − Δdistance_to_goal − 0.001.
    ObjectNav,
}

/// The terms of one step's reward, kept apart for recording.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardTerms {
    /// Success bonus.
    pub success: f32,
    /// Angle-success bonus (ZSON).
    pub angle_success: f32,
    /// −Δdistance_to_goal (progress).
    pub progress: f32,
    /// −Δangle_to_goal (ZSON, near the goal).
    pub angle_progress: f32,
    /// The constant slack penalty.
    pub slack: f32,
}

impl RewardTerms {
    /// The terms' names, in the order of [`Self::values`] (as recordings list them).
    pub const NAMES: [&'static str; 5] = [
        "success",
        "angle_success",
        "progress",
        "angle_progress",
        "slack",
    ];

    /// The terms, in the order of [`Self::NAMES`].
    pub fn values(&self) -> [f32; 5] {
        [
            self.success,
            self.angle_success,
            self.progress,
            self.angle_progress,
            self.slack,
        ]
    }

    /// The reward: the sum of the terms.
    pub fn total(&self) -> f32 {
        self.success + self.angle_success + self.progress + self.angle_progress + self.slack
    }
}

/// What the reward needs to know about a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardInput {
    /// Success this step (STOP inside the success area).
    pub success: bool,
    /// Angle success this step.
    pub angle_success: bool,
    /// distance_to_goal before and after the step.
    pub distance: (f32, f32),
    /// angle_to_goal before and after the step, radians.
    pub angle: (f32, f32),
}

impl RewardKind {
    /// The reward terms for a step.
    pub fn terms(&self, s: &RewardInput) -> RewardTerms {
        let finite = |d: f32| if d.is_finite() { d } else { 0.0 };
        let progress = finite(-(s.distance.1 - s.distance.0));
        match *self {
            RewardKind::Zson { angle_radius } => RewardTerms {
                success: if s.success { 5.0 } else { 0.0 },
                angle_success: if s.angle_success { 5.0 } else { 0.0 },
                progress,
                angle_progress: if s.distance.1 < angle_radius {
                    finite(-(s.angle.1 - s.angle.0))
                } else {
                    0.0
                },
                slack: -0.01,
            },
            RewardKind::ObjectNav => RewardTerms {
                success: if s.success { 2.5 } else { 0.0 },
                angle_success: 0.0,
                progress,
                angle_progress: 0.0,
                slack: -0.001,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zson_reward_terms() {
        let k = RewardKind::Zson { angle_radius: 1.0 };
        // Moving 0.25 m closer far from the goal: progress only, angle ignored.
        let r = k.terms(&RewardInput {
            success: false,
            angle_success: false,
            distance: (3.0, 2.75),
            angle: (1.0, 0.5),
        });
        assert!((r.total() - (0.25 - 0.01)).abs() < 1e-6);
        assert_eq!(r.angle_progress, 0.0);
        // Near the goal, turning 30° towards the goal heading counts.
        let turn = std::f32::consts::FRAC_PI_6;
        let r = k.terms(&RewardInput {
            success: false,
            angle_success: false,
            distance: (0.8, 0.8),
            angle: (1.0, 1.0 - turn),
        });
        assert!((r.angle_progress - turn).abs() < 1e-6);
        // STOP with success and angle success: 10 − 0.01.
        let r = k.terms(&RewardInput {
            success: true,
            angle_success: true,
            distance: (0.5, 0.5),
            angle: (0.2, 0.2),
        });
        assert!((r.total() - 9.99).abs() < 1e-6);
    }

    #[test]
    fn objectnav_reward_terms() {
        let r = RewardKind::ObjectNav.terms(&RewardInput {
            success: true,
            angle_success: true,
            distance: (0.3, 0.05),
            angle: (0.0, 0.0),
        });
        assert!((r.total() - (2.5 + 0.25 - 0.001)).abs() < 1e-6);
        assert_eq!(r.angle_success, 0.0);
        // An unreachable distance gives no progress term rather than NaN.
        let r = RewardKind::ObjectNav.terms(&RewardInput {
            success: false,
            angle_success: false,
            distance: (f32::INFINITY, 2.0),
            angle: (0.0, 0.0),
        });
        assert!(r.total().is_finite());
    }
}
