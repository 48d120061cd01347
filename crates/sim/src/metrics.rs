//! The per-episode metrics, under Habitat's names. This module is the one definition of SPL and
//! SoftSPL that zson uses (analysis recomputes nothing differently).

/// Habitat's metric names, as written to every file.
pub mod names {
    /// 1 when STOP was called inside the success area.
    pub const SUCCESS: &str = "success";
    /// Success weighted by path length.
    pub const SPL: &str = "spl";
    /// Progress weighted by path length.
    pub const SOFT_SPL: &str = "soft_spl";
    /// Geodesic distance to the goal at the end.
    pub const DISTANCE_TO_GOAL: &str = "distance_to_goal";
    /// Number of collisions.
    pub const COLLISIONS: &str = "collisions.count";
    /// Number of actions taken.
    pub const NUM_STEPS: &str = "num_steps";
    /// ImageNav: success with the heading within the angle threshold.
    pub const ANGLE_SUCCESS: &str = "angle_success";
    /// ImageNav: angle between agent and goal headings at the end, radians.
    pub const ANGLE_TO_GOAL: &str = "angle_to_goal";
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
