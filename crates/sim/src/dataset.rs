//! Episode datasets in Habitat's gzip-JSON layout (PointNav/ImageNav v1 and ObjectNav v1 keys), so
//! Habitat users recognise them, with a `zson` block for what Habitat has no key for (the agent
//! configuration the starts were checked for, room-qualified and compound goals).
//!
//! Loading validates every episode and names the file, the episode and the field of anything wrong.

use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;

use serde_json::{Map, Value, json};

use crate::category::Category;
use crate::config::AgentConfig;
use crate::generator::SceneGenerator;
use crate::geom::{Vec2, heading_quaternion, quaternion_heading};
use crate::geometry::SceneGeometry;
use crate::nav::NavGrid;
use crate::room::RoomType;
use crate::task::{Episode, Goal, GoalInstance, ObjectGoal};

/// The task a dataset holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskKind {
    /// ObjectNav v1 layout.
    ObjectNav,
    /// PointNav / ImageNav v1 layout.
    ImageNav,
}

impl TaskKind {
    /// "objectnav" or "imagenav".
    pub fn name(self) -> &'static str {
        match self {
            TaskKind::ObjectNav => "objectnav",
            TaskKind::ImageNav => "imagenav",
        }
    }

    /// Parses "objectnav" or "imagenav".
    pub fn from_name(s: &str) -> Option<TaskKind> {
        match s.trim().to_ascii_lowercase().as_str() {
            "objectnav" => Some(TaskKind::ObjectNav),
            "imagenav" => Some(TaskKind::ImageNav),
            _ => None,
        }
    }
}

/// A set of episodes.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The task.
    pub task: TaskKind,
    /// The agent configuration the starts are navigable for ("A" or "B").
    pub config: String,
    /// The episodes, in file order.
    pub episodes: Vec<Episode>,
}

/// A dataset that cannot be used.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {}{message}", match (.episode, .field) {
    (Some(e), Some(f)) => format!("episode {e}: field `{f}`: "),
    (Some(e), None) => format!("episode {e}: "),
    (None, Some(f)) => format!("field `{f}`: "),
    (None, None) => String::new(),
})]
pub struct DatasetError {
    /// The file.
    pub file: String,
    /// The episode id, when one episode is at fault.
    pub episode: Option<String>,
    /// The field at fault.
    pub field: Option<String>,
    /// What is wrong.
    pub message: String,
}

fn num(v: f32) -> Value {
    // Rounded to 0.1 mm / 1e-6 so that files are compact and stable.
    json!((f64::from(v) * 1e6).round() / 1e6)
}

fn pos3(p: [f32; 2]) -> Value {
    json!([num(p[0]), 0.0, num(p[1])])
}

fn rot(h: f32) -> Value {
    let q = heading_quaternion(h);
    json!([num(q[0]), num(q[1]), num(q[2]), num(q[3])])
}

impl Dataset {
    /// The dataset as Habitat-layout JSON.
    pub fn to_json(&self) -> Value {
        let mut episodes = Vec::new();
        let mut goals_by_category: BTreeMap<String, Value> = BTreeMap::new();
        for e in &self.episodes {
            let mut ep = Map::new();
            ep.insert("episode_id".into(), json!(e.episode_id));
            ep.insert("scene_id".into(), json!(e.scene_id));
            ep.insert("start_position".into(), pos3(e.start_position));
            ep.insert("start_rotation".into(), rot(e.start_heading));
            ep.insert(
                "info".into(),
                json!({"geodesic_distance": num(e.geodesic_distance)}),
            );
            match &e.goal {
                Goal::Image { position, heading } => {
                    ep.insert("goals".into(), json!([{"position": pos3(*position), "rotation": rot(*heading), "radius": null}]));
                }
                Goal::Object(g) => {
                    ep.insert("goals".into(), json!([]));
                    ep.insert("object_category".into(), json!(g.category.name()));
                    let key = format!("{}_{}", e.scene_id, g.text);
                    ep.insert(
                        "zson".into(),
                        json!({"goal_text": g.text, "goal_room": g.room.map(|r| r.name()), "goal_with": g.with.map(|c| c.name()), "goals_key": key}),
                    );
                    goals_by_category.entry(key).or_insert_with(|| {
                        Value::Array(
                            g.instances
                                .iter()
                                .map(|i| {
                                    json!({
                                        "object_id": i.object,
                                        "object_category": g.category.name(),
                                        "position": pos3(i.position),
                                        "view_points": i.view_points.iter().map(|v| json!({"agent_state": {"position": pos3(*v), "rotation": [0.0, 0.0, 0.0, 1.0]}})).collect::<Vec<_>>(),
                                    })
                                })
                                .collect(),
                        )
                    });
                }
            }
            episodes.push(Value::Object(ep));
        }
        let mut root = Map::new();
        root.insert("episodes".into(), Value::Array(episodes));
        root.insert(
            "zson".into(),
            json!({"task": self.task.name(), "config": self.config, "format": 1}),
        );
        if self.task == TaskKind::ObjectNav {
            root.insert(
                "goals_by_category".into(),
                Value::Object(goals_by_category.into_iter().collect()),
            );
            root.insert(
                "category_to_task_category_id".into(),
                Value::Object(
                    Category::ALL
                        .iter()
                        .map(|c| (c.name().to_string(), json!(c.index())))
                        .collect(),
                ),
            );
        }
        Value::Object(root)
    }

    /// Writes `FILE.json.gz` (atomically: a temporary file renamed into place).
    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let err = |m: String| DatasetError {
            file: path.display().to_string(),
            episode: None,
            field: None,
            message: m,
        };
        let tmp = path.with_extension("tmp");
        let file = std::fs::File::create(&tmp).map_err(|e| err(e.to_string()))?;
        let mut gz = flate2::write::GzEncoder::new(file, flate2::Compression::default());
        let text = serde_json::to_vec(&self.to_json()).map_err(|e| err(e.to_string()))?;
        gz.write_all(&text).map_err(|e| err(e.to_string()))?;
        gz.finish().map_err(|e| err(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| err(e.to_string()))
    }

    /// Reads and validates a dataset (gzip JSON, or plain JSON).
    pub fn load(path: &Path, generator: &SceneGenerator) -> Result<Dataset, DatasetError> {
        let file = path.display().to_string();
        let err = |m: String| DatasetError {
            file: file.clone(),
            episode: None,
            field: None,
            message: m,
        };
        let bytes = std::fs::read(path).map_err(|e| err(e.to_string()))?;
        let text = if bytes.starts_with(&[0x1f, 0x8b]) {
            let mut s = String::new();
            flate2::read::GzDecoder::new(&bytes[..])
                .read_to_string(&mut s)
                .map_err(|e| err(format!("not valid gzip: {e}")))?;
            s
        } else {
            String::from_utf8(bytes).map_err(|_| err("not UTF-8 JSON".into()))?
        };
        let v: Value = serde_json::from_str(&text).map_err(|e| err(format!("not JSON: {e}")))?;
        Self::from_json(&v, &file, generator)
    }

    /// Validates parsed JSON (see [`Dataset::load`]); `file` names the source in errors.
    pub fn from_json(
        v: &Value,
        file: &str,
        generator: &SceneGenerator,
    ) -> Result<Dataset, DatasetError> {
        let at = |episode: Option<&str>, field: &str, message: String| DatasetError {
            file: file.to_string(),
            episode: episode.map(str::to_string),
            field: Some(field.to_string()),
            message,
        };
        let eps = v
            .get("episodes")
            .and_then(Value::as_array)
            .ok_or_else(|| at(None, "episodes", "missing or not a list".into()))?;
        let zson = v.get("zson");
        let config_name = zson
            .and_then(|z| z.get("config"))
            .and_then(Value::as_str)
            .unwrap_or("B")
            .to_string();
        let config = AgentConfig::preset(&config_name).ok_or_else(|| {
            at(
                None,
                "zson.config",
                format!("unknown configuration {config_name:?} (expected A or B)"),
            )
        })?;
        let goals_by_category = v.get("goals_by_category").and_then(Value::as_object);
        let task = match zson.and_then(|z| z.get("task")).and_then(Value::as_str) {
            Some(t) => TaskKind::from_name(t)
                .ok_or_else(|| at(None, "zson.task", format!("unknown task {t:?}")))?,
            None if goals_by_category.is_some() => TaskKind::ObjectNav,
            None => TaskKind::ImageNav,
        };
        let mut scenes: HashMap<String, (Arc<SceneGeometry>, NavGrid)> = HashMap::new();
        let mut out = Vec::with_capacity(eps.len());
        for (k, e) in eps.iter().enumerate() {
            let id = match e.get("episode_id") {
                Some(Value::String(s)) => s.clone(),
                Some(Value::Number(n)) => n.to_string(),
                _ => return Err(at(Some(&format!("#{k}")), "episode_id", "missing".into())),
            };
            let eid = Some(id.as_str());
            let scene_id = e
                .get("scene_id")
                .and_then(Value::as_str)
                .ok_or_else(|| at(eid, "scene_id", "missing or not a string".into()))?;
            let get_arr =
                |field: &str, n: usize, val: Option<&Value>| -> Result<Vec<f32>, DatasetError> {
                    let a = val
                        .and_then(Value::as_array)
                        .ok_or_else(|| at(eid, field, "missing or not a list".into()))?;
                    let xs: Option<Vec<f32>> =
                        a.iter().map(|x| x.as_f64().map(|f| f as f32)).collect();
                    match xs {
                        Some(xs) if xs.len() == n && xs.iter().all(|x| x.is_finite()) => Ok(xs),
                        _ => Err(at(eid, field, format!("expected {n} finite numbers"))),
                    }
                };
            let sp = get_arr("start_position", 3, e.get("start_position"))?;
            let sr = get_arr("start_rotation", 4, e.get("start_rotation"))?;
            let geodesic = e
                .get("info")
                .and_then(|i| i.get("geodesic_distance"))
                .and_then(Value::as_f64)
                .ok_or_else(|| {
                    at(
                        eid,
                        "info.geodesic_distance",
                        "missing or not a number".into(),
                    )
                })? as f32;
            if !scenes.contains_key(scene_id) {
                let scene = generator
                    .from_scene_id(scene_id)
                    .ok_or_else(|| at(eid, "scene_id", format!("unknown scene {scene_id:?} (expected synth/<train|val|test>/<index>)")))?
                    .map_err(|e| at(eid, "scene_id", e.to_string()))?;
                let geo = Arc::new(
                    SceneGeometry::new(scene).map_err(|e| at(eid, "scene_id", e.to_string()))?,
                );
                let nav = NavGrid::new(&geo, config.radius, config.height);
                scenes.insert(scene_id.to_string(), (geo, nav));
            }
            let (geo, nav) = &scenes[scene_id];
            let start = Vec2::new(sp[0], sp[2]);
            if !nav.is_navigable(start) {
                return Err(at(
                    eid,
                    "start_position",
                    format!(
                        "[{:.2}, {:.2}, {:.2}] is off the navigable area for configuration {}",
                        sp[0], sp[1], sp[2], config.name
                    ),
                ));
            }
            let goal = match task {
                TaskKind::ImageNav => {
                    let g = e
                        .get("goals")
                        .and_then(Value::as_array)
                        .and_then(|g| g.first())
                        .ok_or_else(|| at(eid, "goals", "missing or empty".into()))?;
                    let p = get_arr("goals[0].position", 3, g.get("position"))?;
                    let heading = match g.get("rotation") {
                        Some(r) if !r.is_null() => {
                            let q = get_arr("goals[0].rotation", 4, Some(r))?;
                            quaternion_heading([q[0], q[1], q[2], q[3]])
                        }
                        _ => 0.0,
                    };
                    Goal::Image {
                        position: [p[0], p[2]],
                        heading,
                    }
                }
                TaskKind::ObjectNav => {
                    let cat_name = e
                        .get("object_category")
                        .and_then(Value::as_str)
                        .ok_or_else(|| at(eid, "object_category", "missing".into()))?;
                    let category = Category::from_name(cat_name).ok_or_else(|| {
                        at(
                            eid,
                            "object_category",
                            format!("unknown category {cat_name:?}"),
                        )
                    })?;
                    let ext = e.get("zson");
                    let text = ext
                        .and_then(|z| z.get("goal_text"))
                        .and_then(Value::as_str)
                        .map(str::to_string)
                        .unwrap_or_else(|| crate::episodes::category_text(category));
                    let room = match ext.and_then(|z| z.get("goal_room")).and_then(Value::as_str) {
                        Some(r) => Some(RoomType::from_name(r).ok_or_else(|| {
                            at(eid, "zson.goal_room", format!("unknown room type {r:?}"))
                        })?),
                        None => None,
                    };
                    let with = match ext.and_then(|z| z.get("goal_with")).and_then(Value::as_str) {
                        Some(c) => Some(Category::from_name(c).ok_or_else(|| {
                            at(eid, "zson.goal_with", format!("unknown category {c:?}"))
                        })?),
                        None => None,
                    };
                    // Habitat's key is "<scene>_<category>"; zson's goals_key allows qualified goals.
                    let key = ext
                        .and_then(|z| z.get("goals_key"))
                        .and_then(Value::as_str)
                        .map(str::to_string)
                        .unwrap_or_else(|| format!("{scene_id}_{cat_name}"));
                    let goals = goals_by_category
                        .and_then(|g| g.get(&key))
                        .and_then(Value::as_array)
                        .ok_or_else(|| at(eid, "goals_by_category", format!("no entry {key:?}")))?;
                    let mut instances = Vec::new();
                    for (gi, g) in goals.iter().enumerate() {
                        let f = |s: &str| format!("goals_by_category[{key:?}][{gi}].{s}");
                        let object = g
                            .get("object_id")
                            .and_then(Value::as_u64)
                            .ok_or_else(|| at(eid, &f("object_id"), "missing".into()))?
                            as u32;
                        let obj = geo.scene.objects.get(object as usize).ok_or_else(|| {
                            at(
                                eid,
                                &f("object_id"),
                                format!("scene {scene_id} has no object {object}"),
                            )
                        })?;
                        if obj.category != category {
                            return Err(at(
                                eid,
                                &f("object_id"),
                                format!(
                                    "object {object} is a {}, not a {}",
                                    obj.category, category
                                ),
                            ));
                        }
                        let vps = g
                            .get("view_points")
                            .and_then(Value::as_array)
                            .ok_or_else(|| at(eid, &f("view_points"), "missing".into()))?;
                        let mut view_points = Vec::with_capacity(vps.len());
                        for vp in vps {
                            let p = get_arr(
                                &f("view_points[].agent_state.position"),
                                3,
                                vp.get("agent_state").and_then(|a| a.get("position")),
                            )?;
                            view_points.push([p[0], p[2]]);
                        }
                        let p = get_arr(&f("position"), 3, g.get("position"))?;
                        instances.push(GoalInstance {
                            object,
                            position: [p[0], p[2]],
                            view_points,
                        });
                    }
                    if instances.iter().all(|i| i.view_points.is_empty()) {
                        return Err(at(
                            eid,
                            "goals_by_category",
                            format!("{key:?} has no view points"),
                        ));
                    }
                    Goal::Object(ObjectGoal {
                        text,
                        category,
                        room,
                        with,
                        instances,
                    })
                }
            };
            if !(geodesic.is_finite() && geodesic >= 0.0) {
                return Err(at(
                    eid,
                    "info.geodesic_distance",
                    format!("{geodesic} is not a finite non-negative distance"),
                ));
            }
            out.push(Episode {
                episode_id: id,
                scene_id: scene_id.to_string(),
                start_position: [start.x, start.y],
                start_heading: quaternion_heading([sr[0], sr[1], sr[2], sr[3]]),
                goal,
                geodesic_distance: geodesic,
            });
        }
        Ok(Dataset {
            task,
            config: config.name.to_string(),
            episodes: out,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episodes::{imagenav_episodes, objectnav_episodes};
    use crate::generator::Split;

    fn objectnav() -> Dataset {
        let g = SceneGenerator::new();
        let geo = SceneGeometry::new(g.split_scene(Split::Val, 0).unwrap()).unwrap();
        let nav = NavGrid::new(&geo, 0.18, 0.88);
        let episodes = objectnav_episodes(&geo, &nav, &Category::HM3D, 4, 1, 1.0);
        Dataset {
            task: TaskKind::ObjectNav,
            config: "B".into(),
            episodes,
        }
    }

    fn close(a: &Dataset, b: &Dataset) {
        assert_eq!(a.episodes.len(), b.episodes.len());
        for (x, y) in a.episodes.iter().zip(&b.episodes) {
            assert_eq!(x.episode_id, y.episode_id);
            assert!((x.start_position[0] - y.start_position[0]).abs() < 1e-5);
            assert!((x.geodesic_distance - y.geodesic_distance).abs() < 1e-5);
            assert!((crate::geom::wrap_angle(x.start_heading - y.start_heading)).abs() < 1e-4);
            assert_eq!(x.task_name(), y.task_name());
        }
    }

    #[test]
    fn objectnav_round_trips_through_gzip() {
        let d = objectnav();
        assert!(!d.episodes.is_empty());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("val.json.gz");
        d.save(&p).unwrap();
        let back = Dataset::load(&p, &SceneGenerator::new()).unwrap();
        close(&d, &back);
        let v = d.to_json();
        assert!(
            v["goals_by_category"]
                .as_object()
                .unwrap()
                .keys()
                .all(|k| k.starts_with("synth/val/0_"))
        );
        assert!(v["episodes"][0]["info"]["geodesic_distance"].is_number());
        assert!(
            v["goals_by_category"]
                .as_object()
                .unwrap()
                .values()
                .next()
                .unwrap()[0]["view_points"][0]["agent_state"]["position"]
                .is_array()
        );
    }

    #[test]
    fn imagenav_round_trips() {
        let g = SceneGenerator::new();
        let geo = SceneGeometry::new(g.split_scene(Split::Val, 1).unwrap()).unwrap();
        let nav = NavGrid::new(&geo, 0.1, 1.5);
        let d = Dataset {
            task: TaskKind::ImageNav,
            config: "A".into(),
            episodes: imagenav_episodes(&geo, &nav, 3, 2, 1.5, 3.0),
        };
        let back = Dataset::from_json(&d.to_json(), "mem", &g).unwrap();
        close(&d, &back);
    }

    fn refused(mutate: impl FnOnce(&mut Value)) -> String {
        let mut v = objectnav().to_json();
        mutate(&mut v);
        Dataset::from_json(&v, "data/val.json.gz", &SceneGenerator::new())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn bad_episodes_are_refused_naming_file_episode_and_field() {
        let e = refused(|v| {
            v["episodes"][1]
                .as_object_mut()
                .unwrap()
                .remove("start_rotation");
        });
        assert!(
            e.starts_with("data/val.json.gz: episode 1: field `start_rotation`"),
            "{e}"
        );
        let e = refused(|v| v["episodes"][0]["scene_id"] = json!("hm3d/nowhere"));
        assert!(
            e.contains("episode 0: field `scene_id`: unknown scene"),
            "{e}"
        );
        let e = refused(|v| v["episodes"][0]["start_position"] = json!([-50.0, 0.0, -50.0]));
        assert!(
            e.contains("field `start_position`") && e.contains("off the navigable area"),
            "{e}"
        );
        let e = refused(|v| v["episodes"][2]["object_category"] = json!("spaceship"));
        assert!(
            e.contains("episode 2: field `object_category`: unknown category \"spaceship\""),
            "{e}"
        );
        let e = refused(|v| {
            v["episodes"][0]["info"]
                .as_object_mut()
                .unwrap()
                .remove("geodesic_distance");
        });
        assert!(e.contains("info.geodesic_distance"), "{e}");
    }
}
