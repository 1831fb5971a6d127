//! `radiosity thermal` end to end: the README's worked example (Incropera Ex. 13.5 from a
//! factor file), a scene with exchange and factor outputs, and bad input.

use std::process::Command;

fn radiosity(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_radiosity"))
        .args(args)
        .output()
        .expect("the binary runs")
}

const OVEN: &str = r#"{"names": ["heater", "panel", "side"], "areas": [1, 1, 1],
 "matrix": [[0, 0.5, 0.5], [0.5, 0, 0.5], [0.5, 0.5, 0]]}"#;

const OVEN_BC: &str = r#"{"objects": {"heater": {"emissivity": 0.8, "temperature": 1200.0},
             "panel":  {"emissivity": 0.4, "temperature": 500.0},
             "side":   {"emissivity": 0.9, "insulated": true}},
 "sigma": 5.67e-8}"#;

#[test]
fn readme_example_paint_oven() {
    let dir = tempfile::tempdir().unwrap();
    let (f, bc, out) = (
        dir.path().join("oven.json"),
        dir.path().join("bc.json"),
        dir.path().join("result.json"),
    );
    std::fs::write(&f, OVEN).unwrap();
    std::fs::write(&bc, OVEN_BC).unwrap();
    let o = radiosity(&[
        "thermal",
        "--factors",
        f.to_str().unwrap(),
        "--conditions",
        bc.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let obj = |name: &str| {
        v["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["name"] == name)
            .unwrap()
            .clone()
    };
    let q = obj("heater")["power"].as_f64().unwrap();
    assert!((q / 1e3 - 37.0).abs() < 0.5, "{q}");
    let t = obj("side")["temperature"].as_f64().unwrap();
    assert!((t - 1102.0).abs() < 0.5, "{t}");
    for key in ["area", "emissivity", "heat_flux", "radiosity"] {
        assert!(obj("panel")[key].is_number(), "{key}");
    }
    assert_eq!(v["checks"]["row_sum_max"].as_f64().unwrap(), 1.0);
    assert!(v["checks"]["reciprocity"].as_f64().unwrap() < 1e-12);
}

/// Two unit squares one unit apart, facing each other, open at the sides.
const PLATES: &str = "o bottom\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n\
                      o top\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 8 7 6 5\n";

#[test]
fn scene_with_environment_writes_exchange_and_factors() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    std::fs::write(p("plates.obj"), PLATES).unwrap();
    std::fs::write(
        p("bc.json"),
        r#"{"objects": {"bottom": {"emissivity": 0.9, "temperature": 600},
                        "top": {"emissivity": 0.5, "heat_flux": 0}},
            "environment": {"temperature": 300}}"#,
    )
    .unwrap();
    for extra in [&["--dense"][..], &["--sparse"][..]] {
        let mut args = vec![
            "thermal".to_string(),
            p("plates.obj"),
            "--conditions".into(),
            p("bc.json"),
            "-o".into(),
            p("r.json"),
            "--max-edge".into(),
            "0.25".into(),
            "--factors-out".into(),
            p("f.npz"),
            "--exchange-out".into(),
            p("x.csv"),
            "--per-element".into(),
            "--quiet".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = radiosity(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(p("r.json")).unwrap()).unwrap();
        assert_eq!(v["elements"].as_array().unwrap().len(), 32);
        let objs = v["objects"].as_array().unwrap();
        let total: f64 = objs
            .iter()
            .map(|o| o["power"].as_f64().unwrap())
            .sum::<f64>()
            + v["environment"]["power"].as_f64().unwrap();
        let hot = objs[0]["power"].as_f64().unwrap();
        assert!(hot > 0.0 && total.abs() < 1e-6 * hot, "{total} of {hot}");
        // The insulated top sits between the environment and the bottom.
        let t = objs[1]["temperature"].as_f64().unwrap();
        assert!(t > 300.0 && t < 600.0, "{t}");
        let csv = std::fs::read_to_string(p("x.csv")).unwrap();
        assert!(csv.starts_with("from,to,gebhart,script_f,conductance_W_per_K4"));
        assert!(
            csv.contains("bottom,top,") && csv.contains("top,environment,"),
            "{csv}"
        );
        assert_eq!(&std::fs::read(p("f.npz")).unwrap()[..4], b"PK\x03\x04");
    }
}

#[test]
fn bad_conditions_name_the_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let (f, bc, out) = (
        dir.path().join("oven.json"),
        dir.path().join("bc.json"),
        dir.path().join("result.json"),
    );
    std::fs::write(&f, OVEN).unwrap();
    std::fs::write(
        &bc,
        "{\"objects\": {\n \"heater\": {\"emissivity\": 0.8, \"temperature\": 1200},\n \
         \"panel\": {\"emissivity\": 0.4},\n \"side\": {\"insulated\": true, \"emissivity\": 1}}}",
    )
    .unwrap();
    let o = radiosity(&[
        "thermal",
        "--factors",
        f.to_str().unwrap(),
        "--conditions",
        bc.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bc.json:3:") && err.contains("panel"), "{err}");
    assert!(!out.exists());
}
