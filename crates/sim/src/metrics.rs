//! The per-episode metrics, under Habitat's names ([`Metric`]). This module is the one definition
//! of SPL and SoftSPL that zson uses (analysis recomputes nothing differently).

/// The episode metrics, declared once, handed to `$callback!`: a macro that declares what
/// follows from them (this module's [`Metric`]; zson-record's `EpisodeOutcome` fields with its
/// `metric` and `set_metric`). Each: doc, variant, the outcome's field and type, Habitat's name
/// (every file's), the label tables print, its [`MetricKind`], the JSON schema of its value in
/// files, and serde attributes of the outcome's field. Adding a metric is a line here and its
/// computation (`task::Env::step`, then the eval's outcome).
#[macro_export]
macro_rules! with_metrics {
    ($callback:ident) => {
        $callback! {
            /// 1 when STOP was called inside the success area.
            Success, success: f32, "success", "SR (%)", Rate, r#"{"type": "number"}"#, [];
            /// ImageNav: success with the heading within the angle threshold (0 for ObjectNav).
            AngleSuccess, angle_success: f32, "angle_success", "angle SR (%)", Rate,
            r#"{"type": "number"}"#, [#[serde(default)]];
            /// Success weighted by path length (`metrics::spl`).
            Spl, spl: f32, "spl", "SPL", Measure, r#"{"type": "number"}"#, [];
            /// Progress weighted by path length (`metrics::soft_spl`).
            SoftSpl, soft_spl: f32, "soft_spl", "SoftSPL", Measure, r#"{"type": "number"}"#,
            [#[serde(default)]];
            /// Geodesic distance to the goal at the end, metres (infinite when unreachable; JSON
            /// writes it as null).
            DistanceToGoal, distance_to_goal: f32, "distance_to_goal", "dist_goal", Measure,
            r#"{"type": ["number", "null"]}"#,
            [#[serde(default = "infinite", deserialize_with = "infinite_if_null")]];
            /// ImageNav: angle between agent and goal headings at the end, radians.
            AngleToGoal, angle_to_goal: f32, "angle_to_goal", "angle_goal", Measure,
            r#"{"type": "number"}"#, [#[serde(default)]];
            /// Number of collisions.
            Collisions, collisions: u32, "collisions.count", "collisions", Count,
            r#"{"type": "integer"}"#, [#[serde(default)]];
            /// Number of actions taken.
            NumSteps, num_steps: u32, "num_steps", "steps", Count, r#"{"type": "integer"}"#,
            [#[serde(default)]];
            /// Walked path length, metres.
            PathLength, path_length: f32, "path_length", "path", Measure,
            r#"{"type": "number"}"#, [#[serde(default)]];
        }
    };
}

/// What a metric's values are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MetricKind {
    /// 0 or 1 an episode; tables show its mean as a percentage.
    Rate,
    /// A real-valued measure.
    Measure,
    /// A count (integer columns).
    Count,
}

/// Declares [`Metric`] from [`with_metrics!`]'s list.
macro_rules! declare_metric {
    ($($(#[$doc:meta])* $variant:ident, $field:ident: $ty:ty, $name:literal, $label:literal,
       $kind:ident, $json:literal, [$(#[$serde:meta])*];)*) => {
        /// An episode metric, under Habitat's name: the one list the episode table, the MCAP
        /// schema, the analysis and the programs take their metrics from (declared in
        /// [`with_metrics!`]). The formulas of the two that are not read off the episode directly
        /// are [`spl`] and [`soft_spl`].
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Metric {
            $($(#[$doc])* $variant,)*
        }

        impl Metric {
            /// Every metric, in the episode table's column order.
            pub const ALL: [Metric; [$($name),*].len()] = [$(Metric::$variant),*];

            /// Habitat's name, as every file writes it.
            pub fn name(self) -> &'static str {
                match self {
                    $(Metric::$variant => $name,)*
                }
            }

            /// The column head tables print ("SR (%)" for success, shown as a percentage).
            pub fn label(self) -> &'static str {
                match self {
                    $(Metric::$variant => $label,)*
                }
            }

            /// What its values are.
            pub fn kind(self) -> MetricKind {
                match self {
                    $(Metric::$variant => MetricKind::$kind,)*
                }
            }

            /// The JSON schema of its value in files (the MCAP `/episode` message).
            pub fn json_schema(self) -> &'static str {
                match self {
                    $(Metric::$variant => $json,)*
                }
            }
        }
    };
}

with_metrics!(declare_metric);

impl Metric {
    /// The metric a name names.
    pub fn from_name(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Whether the metric counts (integer columns), rather than measures.
    pub fn is_count(self) -> bool {
        self.kind() == MetricKind::Count
    }

    /// Whether tables show it as a percentage.
    pub fn is_rate(self) -> bool {
        self.kind() == MetricKind::Rate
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
