//! Every SVG the commands write, rendered to PNG with resvg (text through the
//! system fonts) and checked for content: not blank, and with its text drawn.
//!
//! For a person to look at them: `KESTREL_PNG_DIR=/tmp/kestrel-png cargo test
//! -p kestrel-cli --test plots` keeps the PNGs (and the SVGs) there, named
//! `<command>_<file>.png`. `KESTREL_SVG_IN=DIR` (with `KESTREL_PNG_DIR`) also
//! renders and checks every SVG under DIR, e.g. `docs/figures`.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

use common::{kestrel, ok};

use resvg::tiny_skia;
use resvg::usvg;

fn dir(name: &str) -> PathBuf {
    common::temp_dir("plots", name)
}

/// The system fonts, with the generic `sans-serif` (what plotters writes)
/// bound to a family that is installed.
fn fonts() -> Arc<usvg::fontdb::Database> {
    static DB: OnceLock<Arc<usvg::fontdb::Database>> = OnceLock::new();
    DB.get_or_init(|| {
        let mut db = usvg::fontdb::Database::new();
        db.load_system_fonts();
        let families: Vec<String> = db
            .faces()
            .flat_map(|f| f.families.iter().map(|(n, _)| n.clone()))
            .collect();
        let pick = [
            "DejaVu Sans",
            "Liberation Sans",
            "Noto Sans",
            "Arial",
            "Helvetica",
        ]
        .iter()
        .map(|s| s.to_string())
        .find(|f| families.contains(f))
        .or_else(|| families.first().cloned());
        if let Some(f) = pick {
            db.set_sans_serif_family(f);
        }
        Arc::new(db)
    })
    .clone()
}

/// Render SVG text into a pixmap at its own size.
fn render(svg: &str) -> tiny_skia::Pixmap {
    let opt = usvg::Options {
        fontdb: fonts(),
        ..Default::default()
    };
    let tree = usvg::Tree::from_str(svg, &opt).expect("valid SVG");
    let size = tree.size().to_int_size();
    let mut px = tiny_skia::Pixmap::new(size.width(), size.height()).expect("non-empty size");
    resvg::render(&tree, tiny_skia::Transform::default(), &mut px.as_mut());
    px
}

/// Pixels that are not (near) white.
fn inked(px: &tiny_skia::Pixmap) -> usize {
    px.pixels()
        .iter()
        .filter(|p| p.alpha() > 0 && (p.red() < 235 || p.green() < 235 || p.blue() < 235))
        .count()
}

/// The same SVG without its text elements.
fn without_text(svg: &str) -> String {
    let mut out = String::with_capacity(svg.len());
    let mut rest = svg;
    while let Some(i) = rest.find("<text") {
        out.push_str(&rest[..i]);
        match rest[i..].find("</text>") {
            Some(j) => rest = &rest[i + j + "</text>".len()..],
            None => {
                rest = "";
            }
        }
    }
    out.push_str(rest);
    out
}

/// Render every SVG under `d` (recursively); check each has data ink and,
/// where fonts are installed, drawn text. Returns the files checked.
fn check_svgs(command: &str, d: &Path) -> Vec<String> {
    let keep = std::env::var_os("KESTREL_PNG_DIR").map(PathBuf::from);
    if let Some(k) = &keep {
        std::fs::create_dir_all(k).expect("KESTREL_PNG_DIR can be created");
    }
    let mut stack = vec![d.to_path_buf()];
    let mut seen = Vec::new();
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).expect("readable dir") {
            let path = e.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().and_then(|x| x.to_str()) != Some("svg") {
                continue;
            }
            let name = path
                .file_stem()
                .and_then(|s| s.to_str())
                .expect("utf-8 name")
                .to_string();
            let svg = std::fs::read_to_string(&path).expect("svg text");
            let px = render(&svg);
            let total = (px.width() * px.height()) as usize;
            let ink = inked(&px);
            assert!(
                ink * 100 >= total,
                "{command}/{name}.svg: only {ink} of {total} pixels drawn"
            );
            assert!(
                svg.contains("<text"),
                "{command}/{name}.svg: no text at all (titles, axes, legend)"
            );
            if !fonts().is_empty() {
                let bare = inked(&render(&without_text(&svg)));
                assert!(
                    ink > bare + 500,
                    "{command}/{name}.svg: its text draws no pixels ({ink} with, {bare} without): fonts not found?"
                );
            }
            if let Some(k) = &keep {
                px.save_png(k.join(format!("{command}_{name}.png")))
                    .expect("PNG written");
                std::fs::write(k.join(format!("{command}_{name}.svg")), &svg).expect("SVG copied");
            }
            seen.push(name);
        }
    }
    seen.sort();
    seen
}

#[test]
fn demo_plots_render_with_text() {
    let d = dir("demo");
    ok(&kestrel(&[
        "demo",
        "--runs",
        "2",
        "--quiet",
        "--out",
        d.to_str().expect("utf-8"),
    ]));
    let seen = check_svgs("demo", &d);
    assert_eq!(
        seen,
        ["drive0708", "table1", "table2", "vehicle_error"],
        "the demo's plots"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn compare_plots_render_with_text() {
    let d = dir("cmp-sim");
    ok(&kestrel(&[
        "compare",
        "--scenario",
        "paper-uav",
        "--prefilter",
        "butter:2:10",
        "--prefilter",
        "ma:5",
        "--runs",
        "2",
        "--quiet",
        "--out",
        d.to_str().expect("utf-8"),
    ]));
    assert_eq!(check_svgs("compare_scenario", &d), ["compare"]);
    std::fs::remove_dir_all(&d).ok();
    let d = dir("cmp-drive");
    ok(&kestrel(&[
        "compare",
        "--data",
        "drive0708",
        "--prefilter",
        "butter:2:10",
        "--quiet",
        "--out",
        d.to_str().expect("utf-8"),
    ]));
    assert_eq!(check_svgs("compare_drive", &d), ["compare"]);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn report_plots_render_with_text() {
    let d = dir("report");
    ok(&kestrel(&[
        "report",
        "--runs",
        "2",
        "--study-runs",
        "2",
        "--constraint-runs",
        "2",
        "--quiet",
        "--out",
        d.to_str().expect("utf-8"),
    ]));
    let seen = check_svgs("report", &d);
    assert_eq!(
        seen,
        [
            "constraints_outage_drift",
            "drive0708_outage",
            "rms_vs_cutoff",
            "table1",
            "table1_calibrated",
            "table2",
            "vehicle_error",
            "vehicle_nees"
        ]
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn run_and_response_plots_render_with_text() {
    let d = dir("run");
    let ds = d.to_str().expect("utf-8");
    ok(&kestrel(&[
        "simulate",
        "--scenario",
        "paper-vehicle",
        "--seed",
        "3",
        "--duration",
        "60",
        "--out",
        ds,
    ]));
    let p = |f: &str| d.join(f).to_str().expect("utf-8").to_string();
    ok(&kestrel(&[
        "run",
        "--imu",
        &p("imu.csv"),
        "--gnss",
        &p("gnss.csv"),
        "--truth",
        &p("truth.csv"),
        "--config",
        &p("scenario.json"),
        "--out",
        &p("run"),
        "--quiet",
    ]));
    // simulate writes no plot; run writes two.
    assert_eq!(check_svgs("run", &d), ["errors", "trajectory"]);
    let r = dir("response");
    std::fs::create_dir_all(&r).expect("dir");
    ok(&kestrel(&[
        "response",
        "butter:4:10",
        "--fs",
        "100",
        "--plot",
        r.join("bode.svg").to_str().expect("utf-8"),
    ]));
    assert_eq!(check_svgs("response", &r), ["bode"]);
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&r).ok();
}

/// Any directory of SVGs a person wants to look at (`KESTREL_SVG_IN`);
/// nothing to do without it.
#[test]
fn analyze_plots_render_with_text_and_the_spectrogram_image() {
    let d = dir("analyze");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    ok(&kestrel(&[
        "analyze",
        "--format",
        "drive0708",
        "--imu",
        data.join("imu_1934.csv").to_str().expect("utf-8"),
        "--out",
        d.to_str().expect("utf-8"),
        "--quiet",
    ]));
    assert_eq!(
        check_svgs("analyze", &d),
        [
            "allan",
            "spectrogram_accel_x",
            "spectrogram_accel_y",
            "spectrogram_accel_z",
            "spectrogram_gyro_x",
            "spectrogram_gyro_y",
            "spectrogram_gyro_z",
            "spectrum",
        ]
    );
    // The colour field is an embedded PNG: decoded, it covers most of the
    // plot (a PNG that failed to decode would leave it white).
    let svg = std::fs::read_to_string(d.join("spectrogram_gyro_x.svg")).expect("svg");
    let px = render(&svg);
    let total = (px.width() * px.height()) as usize;
    assert!(
        inked(&px) * 2 > total,
        "the spectrogram image covers {} of {total} pixels",
        inked(&px)
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn given_svg_directory_renders_with_text() {
    let Some(d) = std::env::var_os("KESTREL_SVG_IN").map(PathBuf::from) else {
        return;
    };
    let seen = check_svgs("given", &d);
    assert!(!seen.is_empty(), "no SVG under {}", d.display());
}
