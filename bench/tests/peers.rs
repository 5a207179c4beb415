//! The external Rust peer as `bench reconstruct` runs it: openmvg-rs (set up by
//! scripts/setup.sh) on a rendered ci dataset registers every image, lands in the GNSS frame
//! through bench's georegistration, and repeats byte for byte.

use std::path::Path;
use std::process::Command;

fn bench(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bench"))
        .args(args)
        .output()
        .unwrap()
}

fn reconstruct(dataset: &Path, settings: &str, out: &Path) -> serde_json::Value {
    let (d, o) = (dataset.to_str().unwrap(), out.to_str().unwrap());
    let args = [
        "reconstruct",
        d,
        "--method",
        "openmvg-rs",
        "--settings",
        settings,
    ];
    let run = bench(&[&args[..], &["--out", o, "--force"]].concat());
    let log = String::from_utf8_lossy(&run.stderr).to_string();
    assert!(run.status.success(), "openmvg-rs:{settings}: {log}");
    serde_json::from_str(&std::fs::read_to_string(out.join("run.json")).unwrap()).unwrap()
}

#[test]
fn openmvg_rs_registers_georegisters_and_repeats() {
    let root = std::env::temp_dir().join(format!("bench-peers-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let dataset = root.join("uas-seed-ci");
    let ds = dataset.to_str().unwrap();
    let r = bench(&["render", "uas-seed", "--preset", "ci", "--out", ds]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let inputs = dataset::Inputs::read(&dataset).unwrap();
    for engine in ["incremental", "global"] {
        let out = root.join(engine);
        let json = reconstruct(&dataset, engine, &out);
        assert_eq!(json["status"], "ok", "{json}");
        assert_eq!(json["registered"], json["images"], "{json}");
        assert_eq!(json["georegistered"], true, "{json}");
        assert!(
            json["tool_version"]
                .as_str()
                .unwrap()
                .starts_with("openmvg-rs ")
        );
        // In the GNSS frame: every centre within a few metres of its prior (the scene's GNSS is
        // exact; openmvg-rs fits a pinhole to a distorted lens, hence decimetres, not metres).
        let model = geometry::colmap::Reconstruction::read(&out).unwrap();
        for g in &inputs.gnss {
            let im = model.images.values().find(|i| i.name == g.image).unwrap();
            let off = (im.cam_from_world.camera_center() - g.xyz).length();
            assert!(
                off < 2.0,
                "{engine} {}: {off} m from its GNSS prior",
                g.image
            );
        }
        let again = root.join(format!("{engine}-again"));
        reconstruct(&dataset, engine, &again);
        for f in ["cameras.bin", "images.bin", "points3D.bin"] {
            let same = std::fs::read(out.join(f)).unwrap() == std::fs::read(again.join(f)).unwrap();
            assert!(same, "openmvg-rs:{engine} {f} differs between two runs");
        }
    }
    let _ = std::fs::remove_dir_all(&root);
}
