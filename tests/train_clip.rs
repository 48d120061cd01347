//! End to end: zson-train-clip trains, evaluates, checkpoints and resumes as a user runs it.

use std::path::Path;

use zson_agent::encoder::GoalEncoder;
use zson_agent::zclip::encoder::{ZclipEncoder, load};

mod common;
use common::{run, text};

const TRAIN: &str = env!("CARGO_BIN_EXE_zson-train-clip");

fn train(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "--out",
        out.to_str().unwrap(),
        "--batch",
        "8",
        "--houses",
        "3",
        "--eval-every",
        "2",
        "--eval-houses",
        "1",
    ];
    args.extend_from_slice(extra);
    run(TRAIN, &args)
}

#[test]
fn a_short_run_trains_evaluates_and_resumes_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let o = train(&a, &["--steps", "4"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("text→image top-1"), "{}", text(&o));
    let curves = std::fs::read_to_string(a.join("curves.csv")).unwrap();
    let rows: Vec<Vec<&str>> = curves.lines().map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 5, "{curves}");
    assert_eq!(rows[0][0], "step");
    for (i, r) in rows[1..].iter().enumerate() {
        assert_eq!(r.len(), 8);
        let loss: f64 = r[1].parse().unwrap();
        assert!(loss.is_finite() && loss > 0.0, "{curves}");
        // Evaluated at steps 2 and 4: retrieval shares in [0, 1] and the gap.
        let evaluated = (i + 1) % 2 == 0;
        assert_eq!(!r[3].is_empty(), evaluated, "{curves}");
        if evaluated {
            for v in &r[3..] {
                let v: f64 = v.parse().unwrap();
                assert!((0.0..=2.0).contains(&v), "{curves}");
            }
        }
    }
    let (header, _, _) = load(&a.join("zclip.ckpt"), tch::Device::Cpu).unwrap();
    assert_eq!(header.steps, 4);
    assert!(header.trained_by.starts_with("zson-train-clip --steps 4 "));
    let enc = ZclipEncoder::load(&a.join("zclip.ckpt")).unwrap();
    assert_eq!(enc.dim(), 1024);

    // Two steps, then two more resumed: the same weights as four at once.
    let o = train(&b, &["--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&b, &["--steps", "4", "--resume"]);
    assert!(o.status.success(), "{}", text(&o));
    let weights = |p: &Path| {
        let (_, vs, _) = load(&p.join("zclip.ckpt"), tch::Device::Cpu).unwrap();
        let mut v: Vec<(String, tch::Tensor)> = vs.variables().into_iter().collect();
        v.sort_by(|x, y| x.0.cmp(&y.0));
        v
    };
    for ((na, ta), (nb, tb)) in weights(&a).iter().zip(weights(&b).iter()) {
        assert_eq!(na, nb);
        assert!(ta.equal(tb), "{na} differs after resuming");
    }
    assert_eq!(
        std::fs::read_to_string(b.join("curves.csv")).unwrap(),
        curves,
        "the resumed run's curves"
    );
}

#[test]
fn bad_options_and_a_resume_with_other_options_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = run(
        TRAIN,
        &[
            "--out",
            out.to_str().unwrap(),
            "--steps",
            "1",
            "--houses",
            "0",
        ],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("--houses 0"), "{}", text(&o));
    let o = train(&out, &["--steps", "2"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = train(&out, &["--steps", "3", "--resume", "--lr", "0.01"]);
    assert!(!o.status.success());
    let t = text(&o);
    assert!(
        t.contains("trainer.state") && t.contains("--lr: 0.0005 → 0.01"),
        "{t}"
    );
    let empty = dir.path().join("empty");
    let o = train(&empty, &["--steps", "3", "--resume"]);
    assert!(!o.status.success());
    assert!(text(&o).contains("--resume"), "{}", text(&o));
}
