//! zson's one-file formats (checkpoints, goal caches): an 8-byte magic, a `u32` format version,
//! a `u64` length and that many bytes of JSON header, then the body. One definition for both.

/// What is wrong with a file's framing.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The file does not start with the magic.
    #[error("no {0} header")]
    NoHeader(String),
    /// Another format version.
    #[error("format {found}, this build reads {expected}")]
    Format {
        /// The file's version.
        found: u32,
        /// The version this build reads.
        expected: u32,
    },
    /// The header's length does not fit.
    #[error("header too long")]
    HeaderTooLong,
    /// The file ends inside its header.
    #[error("truncated header")]
    Truncated,
}

/// Splits a file's bytes into its JSON header and body, checking the magic and the version.
pub fn split<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    format: u32,
) -> Result<(&'a [u8], &'a [u8]), FrameError> {
    if bytes.len() < 20 || &bytes[..8] != magic {
        return Err(FrameError::NoHeader(
            String::from_utf8_lossy(magic).into_owned(),
        ));
    }
    let found = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
    if found != format {
        return Err(FrameError::Format {
            found,
            expected: format,
        });
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[12..20]);
    let len = usize::try_from(u64::from_le_bytes(len)).map_err(|_| FrameError::HeaderTooLong)?;
    let end = 20usize.checked_add(len).ok_or(FrameError::HeaderTooLong)?;
    let json = bytes.get(20..end).ok_or(FrameError::Truncated)?;
    Ok((json, &bytes[end..]))
}

/// The header part of a file: magic, version, JSON length and JSON.
pub fn header(magic: &[u8; 8], format: u32, json: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(20 + json.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&format.to_le_bytes());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(json);
    out
}

/// Writes a file of `magic`, `format`, the JSON header `json` and `body` to `path`, through a
/// temporary file beside it renamed into place, so no reader sees a half-written file.
pub fn write_file(
    path: &std::path::Path,
    magic: &[u8; 8],
    format: u32,
    json: &[u8],
    body: &[u8],
) -> std::io::Result<()> {
    use std::io::Write as _;
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(&header(magic, format, json))?;
    f.write_all(body)?;
    f.flush()?;
    std::fs::rename(&tmp, path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_and_split_agree_and_refuse_other_files() {
        let mut file = header(b"ZSONTEST", 3, br#"{"a":1}"#);
        file.extend_from_slice(b"body");
        let (json, body) = split(&file, b"ZSONTEST", 3).unwrap();
        assert_eq!((json, body), (&br#"{"a":1}"#[..], &b"body"[..]));
        let e = split(&file, b"ZSONTEST", 4).unwrap_err();
        assert_eq!(
            e,
            FrameError::Format {
                found: 3,
                expected: 4
            }
        );
        assert_eq!(e.to_string(), "format 3, this build reads 4");
        let e = split(&file, b"OTHERMAG", 3).unwrap_err();
        assert_eq!(e.to_string(), "no OTHERMAG header");
        assert_eq!(
            split(&file[..22], b"ZSONTEST", 3).unwrap_err(),
            FrameError::Truncated
        );
    }
}
