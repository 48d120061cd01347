//! Houses from scene JSON files: the layout's rules ([`Scene::validate`]) and, once the house is
//! built, every room's reachability ([`unreachable_room`]).

use std::path::Path;

use crate::geometry::SceneGeometry;
use crate::nav::unreachable_room;
use crate::scene::{Scene, SceneError};

/// Reads and validates a scene JSON file: the rules of [`Scene::validate`], and every room
/// reachable for the widest agent (radius 0.18 m) from the main navigable area. A layout that
/// breaks a rule is refused, never silently fixed.
pub fn scene(path: &Path) -> Result<Scene, SceneError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SceneError::File {
        path: origin.clone(),
        message: e.to_string(),
    })?;
    let scene = Scene::from_json(&text, &origin)?;
    let geo = SceneGeometry::new(scene)?;
    if let Some(r) = unreachable_room(&geo) {
        return Err(SceneError::File {
            path: origin,
            message: format!(
                "room {r} ({}) cannot be reached from the rest of the house by an agent of radius 0.18 m",
                geo.scene.rooms[r].kind
            ),
        });
    }
    Ok(geo.scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::tests::two_rooms;

    #[test]
    fn unreachable_room_in_a_file_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("house.json");
        let mut s = two_rooms();
        std::fs::write(&p, s.to_json()).unwrap();
        assert!(scene(&p).is_ok());
        s.doors.clear();
        std::fs::write(&p, s.to_json()).unwrap();
        let e = scene(&p).unwrap_err().to_string();
        assert!(
            e.contains("house.json") && e.contains("cannot be reached"),
            "{e}"
        );
    }
}
