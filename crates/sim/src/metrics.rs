//! The per-episode metrics, under Habitat's names ([`Metric`]). This module is the one definition
//! of SPL and SoftSPL that zson uses (analysis recomputes nothing differently).

/// An episode metric, under Habitat's name: the one list the episode table, the MCAP schema,
/// the analysis and the programs take their metrics from. The formulas of the two that are not
/// read off the episode directly are [`spl`] and [`soft_spl`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Metric {
    /// 1 when STOP was called inside the success area.
    Success,
    /// ImageNav: success with the heading within the angle threshold.
    AngleSuccess,
    /// Success weighted by path length ([`spl`]).
    Spl,
    /// Progress weighted by path length ([`soft_spl`]).
    SoftSpl,
    /// Geodesic distance to the goal at the end, metres.
    DistanceToGoal,
    /// ImageNav: angle between agent and goal headings at the end, radians.
    AngleToGoal,
    /// Number of collisions.
    Collisions,
    /// Number of actions taken.
    NumSteps,
    /// Walked path length, metres.
    PathLength,
}

impl Metric {
    /// Every metric, in the episode table's column order.
    pub const ALL: [Metric; 9] = [
        Metric::Success,
        Metric::AngleSuccess,
        Metric::Spl,
        Metric::SoftSpl,
        Metric::DistanceToGoal,
        Metric::AngleToGoal,
        Metric::Collisions,
        Metric::NumSteps,
        Metric::PathLength,
    ];

    /// Habitat's name, as every file writes it.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Success => "success",
            Metric::AngleSuccess => "angle_success",
            Metric::Spl => "spl",
            Metric::SoftSpl => "soft_spl",
            Metric::DistanceToGoal => "distance_to_goal",
            Metric::AngleToGoal => "angle_to_goal",
            Metric::Collisions => "collisions.count",
            Metric::NumSteps => "num_steps",
            Metric::PathLength => "path_length",
        }
    }

    /// The metric a name names.
    pub fn from_name(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Whether the metric counts (integer columns), rather than measures.
    pub fn is_count(self) -> bool {
        matches!(self, Metric::Collisions | Metric::NumSteps)
    }

    /// The column head tables print ("SR (%)" for success, shown as a percentage).
    pub fn label(self) -> &'static str {
        match self {
            Metric::Success => "SR (%)",
            Metric::AngleSuccess => "angle SR (%)",
            Metric::Spl => "SPL",
            Metric::SoftSpl => "SoftSPL",
            Metric::DistanceToGoal => "dist_goal",
            Metric::AngleToGoal => "angle_goal",
            Metric::Collisions => "collisions",
            Metric::NumSteps => "steps",
            Metric::PathLength => "path",
        }
    }

    /// Whether tables show it as a percentage.
    pub fn is_rate(self) -> bool {
        matches!(self, Metric::Success | Metric::AngleSuccess)
    }
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// SPL = S · l / max(l, p), with `shortest` the geodesic start distance l and `path` the walked
/// length p. Zero for a failed episode; an episode that starts at the goal scores S.
pub fn spl(success: bool, shortest: f32, path: f32) -> f32 {
    if !success {
        return 0.0;
    }
    let denom = shortest.max(path);
    if denom <= 0.0 { 1.0 } else { shortest / denom }
}

/// SoftSPL = max(0, 1 − d_T / d_0) · l / max(l, p), with d_T the final and d_0 the initial
/// distance to goal.
pub fn soft_spl(final_distance: f32, start_distance: f32, shortest: f32, path: f32) -> f32 {
    let progress = if start_distance > 0.0 {
        (1.0 - final_distance / start_distance).max(0.0)
    } else {
        1.0
    };
    let denom = shortest.max(path);
    let eff = if denom <= 0.0 { 1.0 } else { shortest / denom };
    if progress.is_finite() {
        progress * eff
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spl_on_hand_computed_paths() {
        // Shortest 4 m; walked 5 m: 0.8. Walked exactly the shortest path: 1.
        assert!((spl(true, 4.0, 5.0) - 0.8).abs() < 1e-6);
        assert!((spl(true, 4.0, 4.0) - 1.0).abs() < 1e-6);
        // A path shorter than the geodesic (stopped early inside the radius) is capped at 1.
        assert!((spl(true, 4.0, 3.5) - 1.0).abs() < 1e-6);
        assert_eq!(spl(false, 4.0, 4.0), 0.0);
    }

    #[test]
    fn soft_spl_on_hand_computed_paths() {
        // Started 4 m away, ended 1 m away after walking 6 m: 0.75 · 4/6 = 0.5.
        assert!((soft_spl(1.0, 4.0, 4.0, 6.0) - 0.5).abs() < 1e-6);
        // Ended further than it started: 0.
        assert_eq!(soft_spl(5.0, 4.0, 4.0, 2.0), 0.0);
        // Unreachable end distance counts as no progress.
        assert_eq!(soft_spl(f32::INFINITY, 4.0, 4.0, 2.0), 0.0);
    }
}
