//! The `radiosity` binary end to end: the commands, their outputs, and their errors.

use std::process::Command;

fn radiosity(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_radiosity"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Two unit squares one unit apart, facing each other (Howell C-11: F = 0.199825).
const PLATES: &str = "o bottom\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n\
                      o top\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 8 7 6 5\n";

#[test]
fn view_factors_of_parallel_plates_match_c11() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("plates.obj");
    std::fs::write(&obj, PLATES).unwrap();
    let out = dir.path().join("f.json");
    let o = radiosity(&[
        "view-factors",
        obj.to_str().unwrap(),
        "--quiet",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(v["names"][0], "bottom");
    let f = v["matrix"][0][1].as_f64().unwrap();
    assert!((f - 0.199_824_9).abs() < 1e-6, "{f}");
    assert_eq!(v["matrix"][0][0].as_f64().unwrap(), 0.0);
    // CSV and NPY of the same.
    let csv = dir.path().join("f.csv");
    assert!(radiosity(&[
        "view-factors",
        obj.to_str().unwrap(),
        "--quiet",
        "-o",
        csv.to_str().unwrap()
    ])
    .status
    .success());
    assert!(std::fs::read_to_string(&csv)
        .unwrap()
        .starts_with("from\\to,bottom,top"));
}

#[test]
fn hemicube_factors_of_the_plates_every_way_of_drawing() {
    // C-11 again, sender meshed 20 x 20: the hemicube drawn surface by surface, element by
    // element, and jittered, all within the aliasing error at res 128 (0.3%).
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("plates.obj");
    std::fs::write(&obj, PLATES).unwrap();
    let mut got = Vec::new();
    for extra in [
        &["--hemicube-raster", "surfaces"][..],
        &["--hemicube-raster", "elements"][..],
        &["--hemicube-jitter", "--seed", "5"][..],
    ] {
        let out = dir.path().join("h.json");
        let mut args = vec![
            "view-factors",
            obj.to_str().unwrap(),
            "--form-factors",
            "hemicube",
            "--max-edge",
            "0.05",
            "--group-by",
            "object",
            "--quiet",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = radiosity(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        let f = v["matrix"][0][1].as_f64().unwrap();
        assert!((f - 0.199_824_9).abs() < 0.003 * 0.2, "{extra:?}: {f}");
        got.push(f);
    }
    // Surfaces whole and elements one by one differ only by pixels on element edges.
    assert!((got[0] - got[1]).abs() < 1e-5, "{got:?}");
    assert!(
        got[2] != got[0],
        "the jittered hemicubes sample other pixels"
    );
    let o = radiosity(&["view-factors", "--hemicube-raster", "tiles"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("surfaces"));
}

#[test]
fn bad_input_names_file_and_line_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("bad.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").unwrap();
    let o = radiosity(&["info", obj.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.obj:4:") && err.contains("out of range"),
        "{err}"
    );
    let o = radiosity(&["info", "no-such-scene"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cornell"));
    let o = radiosity(&["render", "--solver", "magic", "-o", "x.png"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("gauss-seidel") && err.contains("southwell"),
        "{err}"
    );
    let o = radiosity(&["render", "--bogus"]);
    assert!(!o.status.success());
}

#[test]
fn render_solve_and_export_write_their_files() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("c.png");
    let stats = dir.path().join("s.json");
    let o = radiosity(&[
        "render",
        "cornell",
        "--quality",
        "preview",
        "--elements",
        "300",
        "--width",
        "48",
        "--height",
        "48",
        "--quiet",
        "-o",
        png.to_str().unwrap(),
        "--stats",
        stats.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(&png).unwrap().starts_with(b"\x89PNG"));
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    for phase in ["load", "mesh", "bvh", "form_factors", "solve", "render"] {
        assert!(s["timings_s"][phase].as_f64().unwrap() >= 0.0, "{phase}");
    }
    assert!(s["converged"].as_bool().unwrap());

    let sol = dir.path().join("sol.json");
    let o = radiosity(&[
        "solve",
        "--elements",
        "300",
        "--quiet",
        "-o",
        sol.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&sol).unwrap()).unwrap();
    let light = v["objects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["name"] == "light")
        .unwrap();
    // The light's radiosity is at least its emission pi * (17, 12, 4).
    assert!(light["radiosity"][0].as_f64().unwrap() >= std::f64::consts::PI * 17.0);

    let ply = dir.path().join("lit.ply");
    let o = radiosity(&[
        "export",
        "--elements",
        "300",
        "--quiet",
        "-o",
        ply.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    assert!(std::fs::read(&ply).unwrap().starts_with(b"ply\n"));
}

/// `--direct pixel` (the default) casts shadow rays toward the light per pixel sample; `--direct
/// mesh` casts none. The direct light varies fastest, so the per-pixel image converges with far
/// fewer elements: on the back wall above the blocks, 600 elements per pixel agree with 2,500
/// within 2%, and better than the 600-element mesh image does (which Gouraud-interpolates the
/// peak of the direct light, low by ~8% there).
#[test]
fn direct_light_per_pixel_or_from_the_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let band = |mode: &str, elements: &str| {
        let img = dir.path().join(format!("{mode}{elements}.pfm"));
        let stats = dir.path().join(format!("{mode}{elements}.json"));
        let o = radiosity(&[
            "render",
            "--elements",
            elements,
            "--width",
            "64",
            "--height",
            "64",
            "--direct",
            mode,
            "--quiet",
            "-o",
            img.to_str().unwrap(),
            "--stats",
            stats.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        let rays = s["light_shadow_rays"].as_u64().unwrap();
        assert_eq!(rays > 0, mode == "pixel", "{mode}: {rays} shadow rays");
        let im = radiosity::io::Image::read(&img).unwrap();
        let mut m = 0.0;
        for y in 18..28 {
            for x in 24..40 {
                m += im.data[y * 64 + x][1] as f64 / (10.0 * 16.0);
            }
        }
        m
    };
    let fine = band("pixel", "2500");
    let pixel = band("pixel", "600");
    let mesh = band("mesh", "600");
    let (ep, em) = ((pixel - fine).abs() / fine, (mesh - fine).abs() / fine);
    assert!(ep < 0.02, "per pixel: 600 elements {pixel} vs 2,500 {fine}");
    assert!(
        ep < em,
        "per pixel {pixel} should beat the mesh {mesh} (fine {fine})"
    );
    let o = radiosity(&["render", "--direct", "sky", "-o", "x.png"]);
    assert!(!o.status.success());
}

/// The Monte Carlo contract: `--solver mc-*`, `--rays`, `--sampler`, `--stats` with the error
/// estimate and rays, `--elements-out` as an (n, 3) float64 .npy in mesh order, the same for
/// every solver; the same scene and mesh flags give the same mesh.
#[test]
fn monte_carlo_solve_writes_stats_and_element_radiosity() {
    let dir = tempfile::tempdir().unwrap();
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let mut arrays = Vec::new();
    for solver in ["mc-shooting", "mc-gathering", "gauss-seidel"] {
        let (out, st, npy) = (p("sol.json"), p("st.json"), p(&format!("{solver}.npy")));
        let mut args = vec![
            "solve",
            "cornell",
            "--elements",
            "300",
            "--solver",
            solver,
            "-q",
            "-o",
            &out,
            "--stats",
            &st,
            "--elements-out",
            &npy,
        ];
        if solver.starts_with("mc") {
            args.extend(["--rays", "300000", "--sampler", "random", "--seed", "3"]);
        }
        let o = radiosity(&args);
        assert!(
            o.status.success(),
            "{solver}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&st).unwrap()).unwrap();
        if solver.starts_with("mc") {
            let e = s["estimated_relative_error"].as_f64().unwrap();
            assert!(e > 0.0 && e < 0.2, "{solver}: {e}");
            assert!(s["rays"].as_u64().unwrap() >= 250_000, "{s}");
            assert!(s["rays_per_second"].as_f64().unwrap() > 0.0);
        }
        let bytes = std::fs::read(&npy).unwrap();
        let header_len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
        let header = std::str::from_utf8(&bytes[10..10 + header_len]).unwrap();
        let n = s["elements"].as_u64().unwrap() as usize;
        assert!(
            header.contains("'<f8'") && header.contains(&format!("({n}, 3)")),
            "{header}"
        );
        let data: Vec<f64> = bytes[10 + header_len..]
            .chunks(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        assert_eq!(data.len(), 3 * n);
        arrays.push(data);
    }
    // Same mesh, same answer up to the Monte Carlo error: mean radiosity within 3%.
    let mean = |a: &[f64]| a.iter().filter(|x| **x < 5.0).sum::<f64>() / a.len() as f64;
    for a in &arrays[..2] {
        let (m, r) = (mean(a), mean(&arrays[2]));
        assert!((m - r).abs() < 0.03 * r, "{m} vs {r}");
    }
}

#[test]
fn rays_is_the_monte_carlo_budget_only() {
    let o = radiosity(&[
        "solve",
        "cornell",
        "--solver",
        "gauss-seidel",
        "--rays",
        "1000",
        "-o",
        "x.json",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--visibility-rays"), "{err}");
    let o = radiosity(&[
        "solve",
        "cornell",
        "--solver",
        "mc-sampling",
        "-o",
        "x.json",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("mc-shooting, mc-gathering"),
        "{err}"
    );
}

/// `--solver auto` (the default): exact form factors on a small mesh, Monte Carlo on a large
/// one, and the summary line says which.
#[test]
fn auto_solver_picks_by_mesh_size_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.json");
    let out = out.to_str().unwrap();
    for (n, want) in [("500", "gauss-seidel"), ("7000", "mc-gathering")] {
        let o = radiosity(&[
            "solve",
            "cornell",
            "--elements",
            n,
            "--quality",
            "preview",
            "-o",
            out,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(want) && err.contains("chosen by --solver auto"),
            "{err}"
        );
    }
}

#[test]
fn too_many_elements_are_refused_at_once() {
    // 100 million elements: refused from the element count, before meshing (the case
    // ran over a minute without a word before this guard).
    let o = radiosity(&[
        "render",
        "cornell",
        "--elements",
        "100000000",
        "-o",
        "x.png",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("elements needs") && err.contains("MiB"),
        "{err}"
    );
}

#[test]
fn export_writes_a_glb_of_a_glb_scene_and_plates_are_two_sided_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let obj = dir.path().join("plates.obj");
    std::fs::write(&obj, PLATES).unwrap();
    let lit = dir.path().join("lit.glb");
    let o = radiosity(&[
        "export",
        obj.to_str().unwrap(),
        "--two-sided",
        "--max-edge",
        "0.5",
        "--quiet",
        "-o",
        lit.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The glb reads back as a scene: 2 plates x 2 sides x 4 elements x 2 triangles.
    let info = radiosity(&["info", lit.to_str().unwrap()]);
    assert!(
        info.status.success(),
        "{}",
        String::from_utf8_lossy(&info.stderr)
    );
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(text.contains("bottom") && text.contains("top"), "{text}");
    let bad = radiosity(&["export", "cornell", "-o", "x.obj"]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains(".ply, .glb"));
}

/// `radiosity info cornell | head -1`: a reader that closes the pipe first ends the output
/// quietly (exit 0), not with a panic (exit 101).
#[test]
fn info_into_a_closed_pipe_exits_cleanly() {
    use std::process::Stdio;
    for json in [false, true] {
        let mut args = vec!["info", "cornell"];
        if json {
            args.push("--json");
        }
        let mut child = Command::new(env!("CARGO_BIN_EXE_radiosity"))
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone before anything is written
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{:?}: {err}", out.status);
        assert!(!err.contains("panicked"), "{err}");
    }
}

/// `--solver hierarchical`: the summary names passes and links, `--stats` carries the
/// hierarchy's figures, and the per-object radiosity is within 3% of exact factors + LU.
#[test]
fn hierarchical_solve_reports_its_links_and_agrees_with_exact() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
    let (hr, st, lu) = (p("hr.json"), p("st.json"), p("lu.json"));
    let o = radiosity(&[
        "solve",
        "cornell",
        "--quality",
        "preview",
        "--solver",
        "hierarchical",
        "-o",
        &hr,
        "--stats",
        &st,
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && err.contains("links"), "{err}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&st).unwrap()).unwrap();
    let h = &s["hierarchy"];
    assert_eq!(s["solver"], "hierarchical");
    assert!(
        h["links"].as_u64().unwrap() > 0 && h["passes"].as_u64().unwrap() >= 2,
        "{h}"
    );
    let o = radiosity(&[
        "solve",
        "cornell",
        "--quality",
        "preview",
        "--solver",
        "direct",
        "-o",
        &lu,
    ]);
    assert!(o.status.success());
    let objects = |f: &str| -> Vec<serde_json::Value> {
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(f).unwrap()).unwrap();
        v["objects"].as_array().unwrap().clone()
    };
    for (a, b) in objects(&hr).iter().zip(&objects(&lu)) {
        if a["name"] == "light" {
            continue;
        }
        for c in 0..3 {
            let (x, y) = (
                a["radiosity"][c].as_f64().unwrap(),
                b["radiosity"][c].as_f64().unwrap(),
            );
            assert!((x - y).abs() <= 0.03 * y, "{a} vs {b}");
        }
    }
}
