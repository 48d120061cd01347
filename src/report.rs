//! How the programs word an error: its context chain, each cause once.

/// `e` and its causes joined by ": ", leaving out a cause whose text the message already holds
/// (the libraries' errors name their file and say their cause, and also hand the cause on as
/// their source, so anyhow's `{:#}` would say it twice).
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Shaped as the libraries' errors are: it says its cause and hands it on as its source.
    #[derive(Debug)]
    struct Named {
        path: String,
        source: std::io::Error,
    }

    impl std::fmt::Display for Named {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{}: {}", self.path, self.source)
        }
    }

    impl std::error::Error for Named {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.source)
        }
    }

    #[test]
    fn a_cause_the_message_already_says_is_said_once() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "Permission denied");
        let e = anyhow::Error::new(Named {
            path: "r.mcap".into(),
            source: io,
        })
        .context("--mcap r.mcap");
        assert_eq!(error_text(&e), "--mcap r.mcap: r.mcap: Permission denied");
        assert_eq!(
            format!("{e:#}"),
            "--mcap r.mcap: r.mcap: Permission denied: Permission denied"
        );
    }

    #[test]
    fn causes_not_yet_said_are_kept_in_order() {
        let e = anyhow::anyhow!("no such file")
            .context("reading x")
            .context("--dataset x");
        assert_eq!(error_text(&e), "--dataset x: reading x: no such file");
    }
}
