//! Agent and sensor configurations, with the ZSON paper's A and B as presets.

use serde::{Deserialize, Serialize};

/// A pinhole camera mounted level on the agent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraSpec {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Horizontal field of view, degrees.
    pub hfov_deg: f32,
    /// Height of the optical centre above the floor, metres.
    pub mount_height: f32,
}

impl CameraSpec {
    /// Focal length in pixels (square pixels: fx = fy).
    pub fn focal(&self) -> f32 {
        (self.width as f32 * 0.5) / (self.hfov_deg.to_radians() * 0.5).tan()
    }

    /// Principal point (cx, cy) in pixels.
    pub fn principal(&self) -> (f32, f32) {
        (self.width as f32 * 0.5, self.height as f32 * 0.5)
    }

    /// The 3×3 intrinsic matrix, row-major.
    pub fn intrinsics(&self) -> [f32; 9] {
        let f = self.focal();
        let (cx, cy) = self.principal();
        [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
    }
}

/// The agent's body, motion and camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AgentConfig {
    /// Preset name ("A", "B") or "custom".
    pub name: &'static str,
    /// Body height, metres (obstacles lower than this block it).
    pub height: f32,
    /// Body radius, metres.
    pub radius: f32,
    /// The RGB (and depth, semantic) camera.
    pub camera: CameraSpec,
    /// MOVE_FORWARD distance, metres.
    pub forward_step: f32,
    /// TURN_LEFT / TURN_RIGHT angle, degrees.
    pub turn_deg: f32,
    /// Slide along obstacles on collision (Habitat's allow_sliding); ZSON turns it off.
    pub allow_sliding: bool,
}

impl AgentConfig {
    /// Configuration A (ImageNav on Gibson in the paper): 1.5 m tall, radius 0.1 m, 128×128 RGB,
    /// HFOV 90° at 1.25 m.
    pub const A: AgentConfig = AgentConfig {
        name: "A",
        height: 1.5,
        radius: 0.1,
        camera: CameraSpec {
            width: 128,
            height: 128,
            hfov_deg: 90.0,
            mount_height: 1.25,
        },
        forward_step: 0.25,
        turn_deg: 30.0,
        allow_sliding: false,
    };

    /// Configuration B (ObjectNav on HM3D / MP3D): 0.88 m tall, radius 0.18 m, 640×480 RGB,
    /// HFOV 79° at 0.88 m.
    pub const B: AgentConfig = AgentConfig {
        name: "B",
        height: 0.88,
        radius: 0.18,
        camera: CameraSpec {
            width: 640,
            height: 480,
            hfov_deg: 79.0,
            mount_height: 0.88,
        },
        forward_step: 0.25,
        turn_deg: 30.0,
        allow_sliding: false,
    };

    /// A preset by name ("A" or "B", any case).
    pub fn preset(name: &str) -> Option<AgentConfig> {
        match name.trim().to_ascii_uppercase().as_str() {
            "A" => Some(Self::A),
            "B" => Some(Self::B),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_match_the_paper() {
        let a = AgentConfig::preset("a").unwrap();
        assert_eq!((a.camera.width, a.camera.height), (128, 128));
        assert!(
            (a.camera.focal() - 64.0).abs() < 1e-3,
            "HFOV 90° at 128 px gives f = 64"
        );
        let b = AgentConfig::preset("B").unwrap();
        assert_eq!((b.radius, b.height), (0.18, 0.88));
        assert_eq!((b.camera.width, b.camera.height), (640, 480));
        assert!(AgentConfig::preset("C").is_none());
        assert_eq!(a.forward_step, 0.25);
        assert_eq!(b.turn_deg, 30.0);
    }
}
