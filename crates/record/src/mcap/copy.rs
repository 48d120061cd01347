//! Copying whole episodes from one zson MCAP into a writer, message for message (`--resume`).

use std::path::Path;

use super::format::{EpisodeMessage, McapError, topics};
use super::raw::{RawMessage, RawMessages};
use super::writer::McapWriter;

/// Copies the first `n` complete episodes of an `.mcap` this writer made into `to` (for
/// `--resume`), message for message and chunk for chunk, and returns their keys
/// `(scene_id, episode_id)` in order. `to` then knows the last copied episode's house, as the
/// writer of `from` did, so the episodes it writes next come out as they did there.
pub fn copy_episodes(
    from: &Path,
    to: &mut McapWriter,
    n: usize,
) -> Result<Vec<(String, String)>, McapError> {
    let mut raw = RawMessages::open(from)?;
    let mut keys = Vec::new();
    let mut buffered: Vec<RawMessage> = Vec::new();
    while keys.len() < n {
        let Some(m) = raw.next_message()? else { break };
        let end = if m.topic == topics::EPISODE {
            match serde_json::from_slice::<EpisodeMessage>(&m.data) {
                Ok(EpisodeMessage::End(o)) => Some((o.scene_id, o.episode_id)),
                Ok(EpisodeMessage::Start(_)) => None,
                Err(e) => {
                    return Err(McapError::Format {
                        path: from.to_path_buf(),
                        what: format!("/episode message: {e}"),
                    });
                }
            }
        } else {
            None
        };
        buffered.push(m);
        if let Some(key) = end {
            // Only whole episodes are copied, each ending its chunk as when it was written.
            for m in buffered.drain(..) {
                to.copy(&m.topic, &m.header, &m.data)?;
            }
            to.flush()?;
            to.set_house(&key.0);
            keys.push(key);
        }
    }
    Ok(keys)
}
