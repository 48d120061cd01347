//! The default blueprint: the viewer's layout of views and containers, with ids derived from
//! their names.

use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes as bp;
use rerun::external::re_sdk_types::blueprint::components as bpc;
use rerun::log::LogMsg;
use rerun::{StoreId, StoreKind, TimePoint, Timeline};

use super::paths;
use super::paths::TIMELINE;
use super::transport::{ChunkLog, Message, store_info};

/// A fixed id for a blueprint part, from its name (so the blueprint's bytes never change).
pub(super) fn part_id(name: &str) -> [u8; 16] {
    // FNV-1a, 128 bits by two 64-bit lanes: ids only need to be distinct and stable.
    let mut out = [0u8; 16];
    for (lane, seed) in [0xcbf2_9ce4_8422_2325u64, 0x8422_2325_cbf2_9ce4]
        .iter()
        .enumerate()
    {
        let mut h = *seed;
        for b in name.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        out[lane * 8..lane * 8 + 8].copy_from_slice(&h.to_le_bytes());
    }
    out[6] = (out[6] & 0x0f) | 0x40; // a version-4 UUID in form
    out[8] = (out[8] & 0x3f) | 0x80;
    out
}

pub(super) fn uuid_text(b: [u8; 16]) -> String {
    let h: String = b.iter().map(|x| format!("{x:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &h[0..8],
        &h[8..12],
        &h[12..16],
        &h[16..20],
        &h[20..32]
    )
}

/// A view of the blueprint: class ("3D", "2D", "TimeSeries", "TextLog", "TextDocument",
/// "BarChart"), title, origin and whether it shows all history up to the cursor.
pub(super) struct View {
    pub(super) class: &'static str,
    pub(super) name: &'static str,
    pub(super) origin: &'static str,
    pub(super) contents: &'static [&'static str],
    pub(super) history: bool,
}

pub(super) enum Part {
    View(View),
    Container(bpc::ContainerKind, &'static str, Vec<f32>, Vec<Part>),
}

impl Part {
    /// The part's blueprint id: the uuid its entity path ends in, and the id the viewport's
    /// root and a container's contents refer to it by.
    pub(super) fn id(&self) -> [u8; 16] {
        match self {
            Part::View(v) => part_id(&format!("view/{}", v.name)),
            Part::Container(_, name, _, _) => part_id(&format!("container/{name}")),
        }
    }

    /// The entity path rerun's viewer looks the part up at: `view/<uuid>` or `container/<uuid>`.
    pub(super) fn path(&self) -> String {
        let kind = match self {
            Part::View(_) => "view",
            Part::Container(..) => "container",
        };
        format!("{kind}/{}", uuid_text(self.id()))
    }

    pub(super) fn log(&self, log: &mut ChunkLog, tp: &TimePoint) {
        match self {
            Part::View(v) => {
                let path = self.path();
                let queries = v.contents.iter().map(|q| bpc::QueryExpression((*q).into()));
                log.row_at(
                    format!("{path}/ViewContents").into(),
                    tp.clone(),
                    &bp::ViewContents::new(queries),
                );
                log.row_at(
                    path.clone().into(),
                    tp.clone(),
                    &bp::ViewBlueprint::new(bpc::ViewClass(v.class.into()))
                        .with_display_name(rerun::components::Name(v.name.into()))
                        .with_space_origin(v.origin),
                );
                if v.history {
                    use rerun::datatypes::{TimeInt, TimeRange, TimeRangeBoundary};
                    let range = rerun::datatypes::VisibleTimeRange {
                        timeline: TIMELINE.into(),
                        range: TimeRange {
                            start: TimeRangeBoundary::Infinite,
                            end: TimeRangeBoundary::CursorRelative(TimeInt(0)),
                        },
                    };
                    log.row_at(
                        format!("{path}/VisibleTimeRanges").into(),
                        tp.clone(),
                        &bp::VisibleTimeRanges::new([bpc::VisibleTimeRange(range)]),
                    );
                }
            }
            Part::Container(kind, name, shares, children) => {
                for c in children {
                    c.log(log, tp);
                }
                let mut arch = bp::ContainerBlueprint::new(*kind)
                    .with_display_name(rerun::components::Name((*name).into()))
                    .with_contents(
                        children
                            .iter()
                            .map(|c| bpc::IncludedContent(c.path().as_str().into())),
                    );
                if !shares.is_empty() {
                    let s = shares.iter().map(|&x| rerun::datatypes::Float32(x));
                    arch = match kind {
                        bpc::ContainerKind::Vertical => arch.with_row_shares(s.map(bpc::RowShare)),
                        _ => arch.with_col_shares(s.map(bpc::ColumnShare)),
                    };
                }
                log.row_at(self.path().into(), tp.clone(), &arch);
            }
        }
    }
}

/// The layout every episode opens with.
pub(super) fn layout() -> Part {
    use bpc::ContainerKind::{Horizontal, Tabs, Vertical};
    let v = |class, name, origin, contents, history| {
        Part::View(View {
            class,
            name,
            origin,
            contents,
            history,
        })
    };
    Part::Container(
        Horizontal,
        "zson episode",
        vec![3.0, 2.0],
        vec![
            Part::Container(
                Vertical,
                "scene and metrics",
                vec![3.0, 2.0],
                vec![
                    v("3D", "house (3D)", paths::WORLD, &["+ $origin/**"], true),
                    v(
                        "TimeSeries",
                        "metrics",
                        paths::METRICS,
                        &["+ $origin/**"],
                        false,
                    ),
                ],
            ),
            Part::Container(
                Vertical,
                "agent",
                vec![2.0, 2.0, 1.5],
                vec![
                    v("2D", "ego RGB", paths::CAMERA, &["+ $origin/**"], false),
                    v("2D", "top-down map", paths::MAP, &["+ $origin/**"], true),
                    Part::Container(
                        Tabs,
                        paths::EPISODE,
                        Vec::new(),
                        vec![
                            v("TextLog", "actions", "actions", &["+ $origin/**"], false),
                            v(
                                "TimeSeries",
                                "reward terms",
                                paths::REWARD_TERMS,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                "goal",
                                paths::EPISODE_GOAL,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "2D",
                                "goal image",
                                paths::GOAL_IMAGE,
                                &["+ $origin/**"],
                                false,
                            ),
                            v(
                                "BarChart",
                                "goal embedding",
                                paths::GOAL_EMBEDDING,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "BarChart",
                                "action probabilities",
                                paths::ACTION_PROBS,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                paths::EPISODE,
                                paths::EPISODE_INFO,
                                &["+ $origin"],
                                false,
                            ),
                            v(
                                "TextDocument",
                                "outcome",
                                paths::OUTCOME,
                                &["+ $origin"],
                                false,
                            ),
                        ],
                    ),
                ],
            ),
        ],
    )
}

/// The blueprint store: the layout, made the application's default.
pub(super) fn blueprint_messages(application_id: &'static str) -> Result<Vec<Message>, String> {
    let store = StoreId::new(StoreKind::Blueprint, application_id, "zson_layout");
    let mut log = ChunkLog::new(store.clone(), 0);
    let tp = TimePoint::default().with(Timeline::new_sequence("blueprint"), 0);
    let root = layout();
    root.log(&mut log, &tp);
    log.row_at(
        "viewport".into(),
        tp.clone(),
        &bp::ViewportBlueprint::new()
            .with_root_container(bpc::RootContainer(rerun::datatypes::Uuid {
                bytes: root.id(),
            }))
            .with_auto_layout(false)
            .with_auto_views(false),
    );
    let mut messages = vec![(store_info(&store), None)];
    messages.extend(log.finish()?);
    messages.push((
        LogMsg::BlueprintActivationCommand(BlueprintActivationCommand {
            blueprint_id: store,
            make_active: true,
            make_default: true,
        }),
        None,
    ));
    Ok(messages)
}
