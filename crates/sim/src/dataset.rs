//! Episode datasets in Habitat's gzip-JSON layout, which habitat-lab's own loaders read as they
//! are (`ObjectNavDatasetV1`, and `PointNavDatasetV1` for ImageNav, as habitat-lab's ImageNav task
//! reads it; tested in `tests/habitat.rs`):
//!
//! - `episode_id` is the episode's index in the file, as text (ObjectNav-v1 renumbers episodes so
//!   on loading, so zson's ids and habitat's results join);
//! - `scene_id` is the scene's file under a scenes folder, `synth/val/3.scene.json`
//!   ([`scene_path`]; `zson-gen --scenes-dir` writes those files);
//! - ObjectNav goals are listed once per house and category in `goals_by_category`, under
//!   Habitat's key `basename(scene_id) + "_" + object_category`, every view point with an `iou`
//!   (`null`: zson does not compute one); both category maps are written;
//! - ImageNav goals hold `position` and `radius` only.
//!
//! What Habitat has no key for goes in each episode's free `info.zson`: an image goal's
//! `goal_rotation`, a goal's text, the room of a room-qualified goal, the second category of a
//! compound one, and the goal objects that qualify (a subset of the house's objects of the
//! category, which habitat would take as the goal); the file's own `zson` block holds the task and
//! the agent configuration the starts were checked for.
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
use crate::scene::{Scene, SceneError};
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

/// The end of a scene's file name under a scenes folder: scene `synth/val/0` is the file
/// `synth/val/0.scene.json`, and a dataset's `scene_id` is that path, as Habitat's datasets name
/// a scene by its file under `scenes_dir`.
pub const SCENE_FILE_SUFFIX: &str = ".scene.json";

/// A dataset's `scene_id` for zson scene `id`: its file, relative to the scenes folder.
pub fn scene_path(id: &str) -> String {
    format!("{id}{SCENE_FILE_SUFFIX}")
}

/// zson's scene id of a dataset or results `scene_id`: a zson scene file, relative or under any
/// scenes folder (Habitat prefixes `scenes_dir`), gives `synth/<split>/<index>`; any other id,
/// such as another dataset's scene, is kept as it is.
pub fn scene_id_of_path(path: &str) -> String {
    let zson = path.strip_suffix(SCENE_FILE_SUFFIX).and_then(|stem| {
        let at = stem
            .rmatch_indices("synth/")
            .map(|(i, _)| i)
            .find(|&i| i == 0 || stem[..i].ends_with('/'))?;
        Some(stem[at..].to_string())
    });
    zson.unwrap_or_else(|| path.to_string())
}

/// The house of dataset `scene_id` (a path from [`scene_path`]): read from its file under
/// `scenes_dir` when one is given, else rebuilt by the generator from its id.
pub fn load_scene(
    scene_id: &str,
    scenes_dir: Option<&Path>,
    generator: &SceneGenerator,
) -> Result<Scene, SceneError> {
    let id = scene_id_of_path(scene_id);
    match scenes_dir {
        Some(dir) => {
            let file = dir.join(scene_path(&id));
            let scene = crate::load::scene(&file)?;
            if scene.id != id {
                return Err(SceneError::File {
                    path: file.display().to_string(),
                    message: format!("holds scene {:?}, expected {id:?}", scene.id),
                });
            }
            Ok(scene)
        }
        None => generator
            .from_scene_id(&id)
            .unwrap_or_else(|| {
                Err(SceneError::File {
                    path: scene_id.to_string(),
                    message: "unknown scene (expected synth/<train|val|test>/<index>, or a scenes folder holding it)".into(),
                })
            }),
    }
}

/// Habitat's key of a house's goals of a category: the scene file's name, `_`, the category.
fn goals_key(scene_file: &str, category: &str) -> String {
    let base = scene_file.rsplit('/').next().unwrap_or(scene_file);
    format!("{base}_{category}")
}

/// The dataset format this zson writes (the `zson.format` key): 2 is habitat-lab's layout.
pub const DATASET_FORMAT: u32 = 2;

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
    /// The dataset as Habitat-layout JSON (see the module's notes).
    pub fn to_json(&self) -> Value {
        let mut episodes = Vec::new();
        // Per key, every goal object any episode names, by object id.
        let mut goals_by_category: BTreeMap<String, BTreeMap<u32, Value>> = BTreeMap::new();
        for (index, e) in self.episodes.iter().enumerate() {
            let scene = scene_path(&e.scene_id);
            let mut ep = Map::new();
            ep.insert("episode_id".into(), json!(index.to_string()));
            ep.insert("scene_id".into(), json!(scene));
            ep.insert("start_position".into(), pos3(e.start_position));
            ep.insert("start_rotation".into(), rot(e.start_heading));
            let mut extra = Map::new();
            match &e.goal {
                Goal::Image { position, heading } => {
                    ep.insert(
                        "goals".into(),
                        json!([{"position": pos3(*position), "radius": null}]),
                    );
                    extra.insert("goal_rotation".into(), rot(*heading));
                }
                Goal::Object(g) => {
                    ep.insert("goals".into(), json!([]));
                    ep.insert("object_category".into(), json!(g.category.name()));
                    extra.insert("goal_text".into(), json!(g.text));
                    extra.insert("goal_room".into(), json!(g.room.map(|r| r.name())));
                    extra.insert("goal_with".into(), json!(g.with.map(|c| c.name())));
                    extra.insert(
                        "goal_objects".into(),
                        json!(g.instances.iter().map(|i| i.object).collect::<Vec<_>>()),
                    );
                    let listed = goals_by_category
                        .entry(goals_key(&scene, g.category.name()))
                        .or_default();
                    for i in &g.instances {
                        listed.entry(i.object).or_insert_with(|| {
                            json!({
                                "object_id": i.object,
                                "object_category": g.category.name(),
                                "position": pos3(i.position),
                                "view_points": i.view_points.iter().map(|v| json!({
                                    "agent_state": {"position": pos3(*v), "rotation": [0.0, 0.0, 0.0, 1.0]},
                                    "iou": null,
                                })).collect::<Vec<_>>(),
                            })
                        });
                    }
                }
            }
            ep.insert(
                "info".into(),
                json!({"geodesic_distance": num(e.geodesic_distance), "zson": extra}),
            );
            episodes.push(Value::Object(ep));
        }
        let mut root = Map::new();
        root.insert("episodes".into(), Value::Array(episodes));
        root.insert(
            "zson".into(),
            json!({"task": self.task.name(), "config": self.config, "format": DATASET_FORMAT}),
        );
        if self.task == TaskKind::ObjectNav {
            root.insert(
                "goals_by_category".into(),
                Value::Object(
                    goals_by_category
                        .into_iter()
                        .map(|(k, goals)| (k, Value::Array(goals.into_values().collect())))
                        .collect(),
                ),
            );
            // zson's categories have one id each, for the task and the scene annotations alike.
            let ids: Map<String, Value> = Category::ALL
                .iter()
                .map(|c| (c.name().to_string(), json!(c.index())))
                .collect();
            root.insert(
                "category_to_task_category_id".into(),
                Value::Object(ids.clone()),
            );
            root.insert(
                "category_to_scene_annotation_category_id".into(),
                Value::Object(ids),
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

    /// Reads and validates a dataset (gzip JSON, or plain JSON); its houses come from
    /// `scenes_dir` when given (see [`load_scene`]).
    pub fn load(
        path: &Path,
        generator: &SceneGenerator,
        scenes_dir: Option<&Path>,
    ) -> Result<Dataset, DatasetError> {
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
        Self::from_json(&v, &file, generator, scenes_dir)
    }

    /// Validates parsed JSON (see [`Dataset::load`]); `file` names the source in errors. Also
    /// reads zson's format 1 (before habitat-lab's loaders were matched): its per-episode `zson`
    /// block, its `goals_key` and its image goals' `rotation`.
    pub fn from_json(
        v: &Value,
        file: &str,
        generator: &SceneGenerator,
        scenes_dir: Option<&Path>,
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
            let scene_file = e
                .get("scene_id")
                .and_then(Value::as_str)
                .ok_or_else(|| at(eid, "scene_id", "missing or not a string".into()))?;
            let scene_id = &scene_id_of_path(scene_file);
            // zson's extras: under `info` (format 2), beside it (format 1).
            let ext = e
                .get("info")
                .and_then(|i| i.get("zson"))
                .or_else(|| e.get("zson"));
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
                let scene = load_scene(scene_file, scenes_dir, generator)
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
                    let rotation = [
                        (
                            "info.zson.goal_rotation",
                            ext.and_then(|z| z.get("goal_rotation")),
                        ),
                        ("goals[0].rotation", g.get("rotation")),
                    ]
                    .into_iter()
                    .find(|(_, r)| r.is_some_and(|r| !r.is_null()));
                    let heading = match rotation {
                        Some((field, r)) => {
                            let q = get_arr(field, 4, r)?;
                            quaternion_heading([q[0], q[1], q[2], q[3]])
                        }
                        None => 0.0,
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
                    // Habitat's key (format 1 named its own in goals_key).
                    let key = ext
                        .and_then(|z| z.get("goals_key"))
                        .and_then(Value::as_str)
                        .map(str::to_string)
                        .unwrap_or_else(|| goals_key(scene_file, cat_name));
                    let chosen: Option<Vec<u64>> = match ext.and_then(|z| z.get("goal_objects")) {
                        None | Some(Value::Null) => None,
                        Some(ids) => Some(
                            ids.as_array()
                                .and_then(|a| a.iter().map(Value::as_u64).collect())
                                .ok_or_else(|| {
                                    at(
                                        eid,
                                        "info.zson.goal_objects",
                                        "expected a list of object ids".into(),
                                    )
                                })?,
                        ),
                    };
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
                        if chosen
                            .as_ref()
                            .is_some_and(|c| !c.contains(&u64::from(object)))
                        {
                            continue;
                        }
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
                    if let Some(c) = &chosen
                        && let Some(absent) = c
                            .iter()
                            .find(|&&id| !instances.iter().any(|i| u64::from(i.object) == id))
                    {
                        return Err(at(
                            eid,
                            "info.zson.goal_objects",
                            format!("object {absent} is not among {key:?}'s goals"),
                        ));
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
        let back = Dataset::load(&p, &SceneGenerator::new(), None).unwrap();
        close(&d, &back);
        let v = d.to_json();
        // Habitat's layout: ids in file order, the scene's file, its goals' key and category maps.
        for (i, e) in v["episodes"].as_array().unwrap().iter().enumerate() {
            assert_eq!(e["episode_id"], json!(i.to_string()));
            assert_eq!(e["scene_id"], "synth/val/0.scene.json");
            assert!(e.get("zson").is_none() && e["info"]["zson"]["goal_text"].is_string());
        }
        let keys: Vec<&String> = v["goals_by_category"].as_object().unwrap().keys().collect();
        assert!(!keys.is_empty());
        for k in &keys {
            let cat = k.strip_prefix("0.scene.json_").unwrap();
            assert!(v["category_to_task_category_id"].get(cat).is_some(), "{k}");
        }
        assert_eq!(
            v["category_to_task_category_id"],
            v["category_to_scene_annotation_category_id"]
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
        let vp = &v["goals_by_category"][keys[0].as_str()][0]["view_points"][0];
        assert_eq!(
            vp.as_object().unwrap().keys().collect::<Vec<_>>(),
            ["agent_state", "iou"]
        );
    }

    #[test]
    fn a_qualified_goal_keeps_its_objects_among_the_houses_goals() {
        let mut d = objectnav();
        let Goal::Object(g) = &d.episodes[0].goal else {
            unreachable!()
        };
        let cat = g.category;
        let all: Vec<u32> = g.instances.iter().map(|i| i.object).collect();
        // Another episode of the category whose goal is only the last instance.
        let mut q = d.episodes[0].clone();
        if let Goal::Object(g) = &mut q.goal {
            g.instances.drain(..g.instances.len() - 1);
            g.text = format!("the last {}", cat.name());
        }
        d.episodes.push(q);
        let v = d.to_json();
        let key = format!("0.scene.json_{}", cat.name());
        let listed: Vec<u64> = v["goals_by_category"][&key]
            .as_array()
            .unwrap()
            .iter()
            .map(|g| g["object_id"].as_u64().unwrap())
            .collect();
        let mut sorted = all.iter().map(|&i| u64::from(i)).collect::<Vec<_>>();
        sorted.sort_unstable();
        assert_eq!(listed, sorted, "every goal object of the category, once");
        let back = Dataset::from_json(&v, "mem", &SceneGenerator::new(), None).unwrap();
        let Goal::Object(g) = &back.episodes.last().unwrap().goal else {
            unreachable!()
        };
        assert_eq!(
            g.instances.iter().map(|i| i.object).collect::<Vec<_>>(),
            [*all.last().unwrap()]
        );
        assert_eq!(g.text, format!("the last {}", cat.name()));
    }

    #[test]
    fn houses_are_read_from_a_scenes_folder_when_given() {
        let d = objectnav();
        let dir = tempfile::tempdir().unwrap();
        let v = d.to_json();
        let e = Dataset::from_json(&v, "mem", &SceneGenerator::new(), Some(dir.path()))
            .unwrap_err()
            .to_string();
        assert!(e.contains("synth/val/0.scene.json"), "{e}");
        let file = dir.path().join("synth/val/0.scene.json");
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        let scene = SceneGenerator::new().split_scene(Split::Val, 0).unwrap();
        std::fs::write(&file, scene.to_json()).unwrap();
        let back = Dataset::from_json(&v, "mem", &SceneGenerator::new(), Some(dir.path())).unwrap();
        close(&d, &back);
        assert_eq!(back.episodes[0].scene_id, "synth/val/0");
    }

    #[test]
    fn scene_paths_give_back_zson_ids() {
        assert_eq!(scene_path("synth/val/3"), "synth/val/3.scene.json");
        for p in [
            "synth/val/3.scene.json",
            "data/scene_datasets/synth/val/3.scene.json",
            "/abs/synth/val/3.scene.json",
        ] {
            assert_eq!(scene_id_of_path(p), "synth/val/3", "{p}");
        }
        for p in [
            "hm3d/val/00800/x.basis.glb",
            "notsynth/val/3.scene.json",
            "synth/val/3",
        ] {
            assert_eq!(scene_id_of_path(p), p);
        }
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
        let v = d.to_json();
        let back = Dataset::from_json(&v, "mem", &g, None).unwrap();
        close(&d, &back);
        // PointNav-v1's goal: a position and a radius; the heading is zson's extra.
        let goal = v["episodes"][0]["goals"][0].as_object().unwrap();
        assert_eq!(goal.keys().collect::<Vec<_>>(), ["position", "radius"]);
        assert!(v["episodes"][0]["info"]["zson"]["goal_rotation"].is_array());
    }

    fn refused(mutate: impl FnOnce(&mut Value)) -> String {
        let mut v = objectnav().to_json();
        mutate(&mut v);
        Dataset::from_json(&v, "data/val.json.gz", &SceneGenerator::new(), None)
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
            e.contains("episode 0: field `scene_id`: hm3d/nowhere: unknown scene"),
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
