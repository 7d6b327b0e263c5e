//! raw.csv and agreement.csv: what is written reads back unchanged; malformed files are
//! errors that name the line.

use std::path::Path;

use fbs_bench::csv::{self, AgreementRow, RawRow, RAW_HEADER};
use fbs_bench::BenchError;

fn rows() -> Vec<RawRow> {
    vec![
        RawRow {
            backend: "cpu1".into(),
            device: "Intel(R) Xeon(R) Processor (1 thread)".into(),
            n: 0,
            width: 16,
            height: 12,
            frame: 0,
            wall_ms: 0.123456789,
            gpu_ms: None,
            hit_pixels: 42,
            cell_tests: 1234,
            image_hash: 0x0000_00ab_cdef_0123,
        },
        RawRow {
            backend: "wgpu".into(),
            device: "GPU, \"quoted\" name, with commas".into(),
            n: 1024,
            width: 1024,
            height: 768,
            frame: 9,
            wall_ms: 1.0 / 3.0,
            gpu_ms: Some(2.0e-7),
            hit_pixels: u64::MAX,
            cell_tests: 0,
            image_hash: u64::MAX,
        },
    ]
}

#[test]
fn raw_round_trips() {
    let dir = tempdir("raw");
    let path = dir.join("raw.csv");
    csv::write_raw(&path, &rows()).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(text.lines().next().unwrap(), RAW_HEADER.join(","));
    assert!(text.lines().nth(1).unwrap().ends_with(",000000abcdef0123"));
    assert_eq!(csv::read_raw(&path).unwrap(), rows());
    // no temporary file left beside it
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
}

#[test]
fn agreement_round_trips() {
    let dir = tempdir("agree");
    let path = dir.join("agreement.csv");
    let rows = vec![
        AgreementRow {
            backend: "cpu".into(),
            n: 4,
            pixels_differing: 0,
            fraction: 0.0,
            max_depth_diff: Some(1.5e-6),
            ok: true,
        },
        AgreementRow {
            backend: "wgpu".into(),
            n: 1024,
            pixels_differing: 7,
            fraction: 7.0 / 196608.0,
            max_depth_diff: None,
            ok: false,
        },
    ];
    csv::write_agreement(&path, &rows).unwrap();
    assert_eq!(csv::read_agreement(&path).unwrap(), rows);
}

#[test]
fn malformed_files_name_the_line() {
    let p = Path::new("x.csv");
    let header = RAW_HEADER.join(",");
    let bad_header = csv::parse_raw(p, "backend,n\n").unwrap_err();
    assert!(
        matches!(bad_header, BenchError::Csv { line: 1, .. }),
        "{bad_header}"
    );
    let short = csv::parse_raw(p, &format!("{header}\ncpu1,dev,0\n")).unwrap_err();
    assert!(matches!(short, BenchError::Csv { line: 2, .. }), "{short}");
    let bad_number = csv::parse_raw(
        p,
        &format!("{header}\ncpu1,dev,zero,16,12,0,1.0,,1,1,0000000000000000\n"),
    )
    .unwrap_err();
    assert!(
        bad_number.to_string().contains("column `n`"),
        "{bad_number}"
    );
    assert_eq!(bad_number.exit_code(), 2);
    assert!(csv::parse_raw(p, "").is_err());
}

fn tempdir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("fbs-bench-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every file under `dir`, recursively.
fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            v.extend(walk(&p));
        } else {
            v.push(p);
        }
    }
    v.sort();
    v
}

/// The committed runs under docs/bench read, and written again they give the same text
/// byte for byte where their header is today's (so what is read is what was written), and
/// the same rows where it is an older one.
#[test]
fn committed_csvs_read_back_the_same() {
    use fbs_bench::{accuracy, scaling};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/bench");
    let mut seen = [0usize; 4];
    for f in walk(&root) {
        let text = std::fs::read_to_string(&f).unwrap_or_default();
        let first = text.lines().next().unwrap_or_default().to_string();
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        let (again, current) = match name.as_str() {
            "raw.csv" => {
                seen[0] += 1;
                let rows = csv::read_raw(&f).unwrap();
                let again = csv::format_raw(&rows).unwrap();
                assert_eq!(csv::parse_raw(&f, &again).unwrap(), rows);
                (again, RAW_HEADER.join(","))
            }
            "agreement.csv" => {
                seen[1] += 1;
                let rows = csv::read_agreement(&f).unwrap();
                let again = csv::format_agreement(&rows).unwrap();
                assert_eq!(csv::parse_agreement(&f, &again).unwrap(), rows);
                (again, csv::AGREEMENT_HEADER.join(","))
            }
            "scaling.csv" => {
                seen[2] += 1;
                let rows = scaling::read(&f).unwrap();
                let again = scaling::format(&rows).unwrap();
                let back = scaling::parse(&f, &again).unwrap();
                // NaN != NaN: compare the rows' text
                assert_eq!(format!("{back:?}"), format!("{rows:?}"), "{}", f.display());
                (again, scaling::HEADER.join(","))
            }
            "accuracy.csv" | "stability.csv" => {
                seen[3] += 1;
                let rows = accuracy::read_rows(&f).unwrap();
                let again = accuracy::format_rows(&rows).unwrap();
                let back = accuracy::parse_rows(&f, &again).unwrap();
                assert_eq!(format!("{back:?}"), format!("{rows:?}"), "{}", f.display());
                (again, accuracy::HEADER.join(","))
            }
            _ => continue,
        };
        if first == current {
            assert!(
                again == text,
                "{} is not written back as it was",
                f.display()
            );
        }
    }
    assert!(seen.iter().all(|&n| n > 0), "{seen:?}");
}
