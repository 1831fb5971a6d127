//! A mutation fuzzer for the scene readers, on stable Rust.
//!
//! Hand-written rather than `cargo-fuzz` (needs nightly) or `bolero` (its libFuzzer engine
//! needs nightly too; on stable it only replays a corpus): a seeded xorshift mutator over the
//! committed seed corpora (`tests/data/fuzz/<reader>/`) with byte flips, inserts, deletes,
//! duplicated and spliced ranges, truncation and a per-reader dictionary of keywords and
//! extreme numbers. Every input is parsed under `catch_unwind`; a panic is a finding, so is an
//! input that takes longer than the hang limit. Inputs are pure functions of (seed, index), so
//! a finding is reproduced from its index alone.
//!
//! Used by `tests/fuzz_readers.rs` (a short run in every `cargo test`) and, with
//! `FUZZ_INPUTS=1000000`, for the recorded campaigns in `FUZZING.md`.

use radiosity::scene::{gltf, mgf, obj, vs3, vtk};
use std::panic::{self, AssertUnwindSafe};
use std::path::Path;
use std::time::{Duration, Instant};

/// The readers under test.
pub const READERS: [&str; 5] = ["obj", "mgf", "vs3", "vtk", "gltf"];

/// Parses one input with a reader; `Ok(true)` if it gave a scene, `Ok(false)` for an error.
pub fn run_reader(reader: &str, data: &[u8]) -> bool {
    let text = String::from_utf8_lossy(data);
    match reader {
        "obj" => {
            // An OBJ part and, after a "%%MTL" line, the MTL file every mtllib resolves to.
            let (o, m) = match text.find("%%MTL") {
                Some(k) => (&text[..k], &text[k + 5..]),
                None => (&text[..], ""),
            };
            let m = m.to_string();
            let resolve = move |_: &str| Some(("fuzz.mtl".to_string(), m.clone()));
            obj::parse(o, "fuzz.obj", &resolve).is_ok()
        }
        "mgf" => {
            // Includes resolve to the input itself (so include cycles and depth are exercised).
            let own = text.to_string();
            let resolve = move |_: &str, _: &str| Some(("fuzz.inc".to_string(), own.clone()));
            let options = mgf::Options {
                segments: 12,
                max_surfaces: 200_000,
                max_work: 2_000_000,
            };
            mgf::parse(&text, "fuzz.mgf", &resolve, options).is_ok()
        }
        "vs3" => vs3::parse(&text, "fuzz.vs3").is_ok(),
        "vtk" => vtk::parse(data, "fuzz.vtk", "fuzz", &vtk::VtkOptions::default()).is_ok(),
        // JSON or GLB bytes; no folder, so only embedded buffers and data URIs resolve.
        "gltf" => gltf::parse(data, "fuzz.gltf", None).is_ok(),
        _ => panic!("unknown reader {reader}"),
    }
}

fn dictionary(reader: &str) -> &'static [&'static str] {
    match reader {
        "obj" => &[
            "v ",
            "f ",
            "vt ",
            "vn ",
            "o ",
            "g ",
            "usemtl ",
            "mtllib ",
            "newmtl ",
            "Kd ",
            "Ke ",
            "/",
            "//",
            "-1",
            "-2147483649",
            "0",
            "1e308",
            "-1e308",
            "nan",
            "inf",
            "1e-320",
            "\\\n",
            "#",
            "\n",
            " ",
            "%%MTL\n",
            "99999999999999999999",
        ],
        "mgf" => &[
            "v ",
            " =\n",
            "p ",
            "n ",
            "f ",
            "fh ",
            " - ",
            "xf ",
            "xf\n",
            "-t 1 2 3 ",
            "-rx 90 ",
            "-s 0 ",
            "-s -2 ",
            "-mx ",
            "-a 1000 ",
            "-a 3 ",
            "-i 7 ",
            "-i 1e9 ",
            "i fuzz.inc\n",
            "o ",
            "o\n",
            "c ",
            "cxy ",
            "cspec 380 780 ",
            "cct ",
            "cmix ",
            "m ",
            "sides ",
            "rd ",
            "ed ",
            "rs ",
            "sph ",
            "cyl ",
            "cone ",
            "ring ",
            "torus ",
            "prism ",
            "ies ",
            "0",
            "-1",
            "1e308",
            "nan",
            "inf",
            "1e-320",
            "\\\n",
            "#",
            "\n",
            " ",
        ],
        "vs3" => &[
            "T ",
            "C ",
            "F ",
            "V ",
            "S ",
            "O ",
            "E ",
            "End",
            "encl=",
            "list=",
            "eps=",
            "emit=",
            "out=",
            "col=",
            "maxU=",
            "maxO=",
            "minO=",
            "row=",
            "0",
            "-1",
            "1e308",
            "nan",
            "inf",
            "!",
            "\n",
            " ",
            "2147483648",
            "3",
            "4",
        ],
        "vtk" => &[
            "# vtk DataFile Version 3.0\n",
            "ASCII\n",
            "BINARY\n",
            "DATASET ",
            "POLYDATA\n",
            "UNSTRUCTURED_GRID\n",
            "POINTS ",
            " float\n",
            " double\n",
            "POLYGONS ",
            "TRIANGLE_STRIPS ",
            "CELLS ",
            "CELL_TYPES ",
            "CELL_DATA ",
            "POINT_DATA ",
            "SCALARS ",
            "FIELD ",
            "LOOKUP_TABLE default\n",
            "OFFSETS ",
            "CONNECTIVITY ",
            " vtktypeint64\n",
            "0",
            "-1",
            "4294967295",
            "1e308",
            "nan",
            "\n",
            " ",
        ],
        "gltf" => &[
            "\"accessors\"",
            "\"bufferViews\"",
            "\"buffers\"",
            "\"buffer\"",
            "\"byteOffset\"",
            "\"byteLength\"",
            "\"byteStride\"",
            "\"componentType\"",
            "5126",
            "5123",
            "5125",
            "5121",
            "\"count\"",
            "\"type\"",
            "\"VEC3\"",
            "\"SCALAR\"",
            "\"MAT4\"",
            "\"indices\"",
            "\"POSITION\"",
            "\"mode\"",
            "\"nodes\"",
            "\"children\"",
            "\"matrix\"",
            "\"scale\"",
            "\"rotation\"",
            "\"translation\"",
            "\"mesh\"",
            "\"meshes\"",
            "\"primitives\"",
            "\"material\"",
            "\"materials\"",
            "\"scene\"",
            "\"scenes\"",
            "\"camera\"",
            "\"yfov\"",
            "\"aspectRatio\"",
            "\"emissiveFactor\"",
            "\"baseColorFactor\"",
            "\"baseColorTexture\"",
            "\"index\"",
            "\"textures\"",
            "\"images\"",
            "\"uri\"",
            "\"doubleSided\"",
            "\"emissiveStrength\"",
            "\"sparse\"",
            "\"extensionsRequired\"",
            "data:application/octet-stream;base64,",
            "AAAA",
            "-1",
            "4294967295",
            "2147483648",
            "1e308",
            "-1e308",
            "1e-320",
            "null",
            "true",
            "[",
            "]",
            "{",
            "}",
            ",",
            ":",
            "\"",
            "glTF",
            "JSON",
            "BIN\0",
        ],
        _ => &[],
    }
}

/// xorshift64*.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }
}

/// Input `index` of a campaign: 1 to 8 mutations of a corpus file.
pub fn input(reader: &str, corpus: &[Vec<u8>], seed: u64, index: u64) -> Vec<u8> {
    let mut rng = Rng::new(seed ^ index.wrapping_mul(0xD6E8_FEB8_6659_FD93));
    let mut d = corpus[rng.below(corpus.len())].clone();
    let dict = dictionary(reader);
    let rounds = 1 + rng.below(8);
    for _ in 0..rounds {
        let n = d.len();
        match rng.below(9) {
            0 if n > 0 => {
                let k = rng.below(n);
                d[k] ^= 1 << rng.below(8);
            }
            1 => {
                let k = rng.below(n + 1);
                d.insert(k, rng.next_u64() as u8);
            }
            2 if n > 0 => {
                let k = rng.below(n);
                let len = 1 + rng.below((n - k).min(64));
                d.drain(k..k + len);
            }
            3 if n > 0 => {
                // Duplicate a range (grows repeated structures).
                let k = rng.below(n);
                let len = 1 + rng.below((n - k).min(256));
                let piece = d[k..k + len].to_vec();
                let at = rng.below(d.len() + 1);
                d.splice(at..at, piece);
            }
            4 if !dict.is_empty() => {
                let w = dict[rng.below(dict.len())].as_bytes();
                let at = rng.below(n + 1);
                d.splice(at..at, w.iter().copied());
            }
            5 => {
                // Splice in a piece of another corpus file.
                let other = &corpus[rng.below(corpus.len())];
                if !other.is_empty() {
                    let k = rng.below(other.len());
                    let len = 1 + rng.below((other.len() - k).min(512));
                    let at = rng.below(n + 1);
                    d.splice(at..at, other[k..k + len].iter().copied());
                }
            }
            6 if n > 0 => {
                d.truncate(rng.below(n));
            }
            7 if n > 0 => {
                // Replace a digit run by an extreme number.
                let k = rng.below(n);
                if let Some(start) = (k..n).find(|&i| d[i].is_ascii_digit()) {
                    let end = (start..n).find(|&i| !d[i].is_ascii_digit()).unwrap_or(n);
                    let w = [
                        "0",
                        "-0",
                        "1e308",
                        "4294967296",
                        "-1",
                        "nan",
                        "18446744073709551616",
                    ][rng.below(7)];
                    d.splice(start..end, w.bytes());
                }
            }
            _ if n > 0 => {
                let k = rng.below(n);
                d[k] = b" \n0123456789-.e#\\/="[rng.below(17)];
            }
            _ => {}
        }
    }
    d
}

/// Reads a reader's seed corpus (every file in its folder).
pub fn corpus(reader: &str) -> Vec<Vec<u8>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz")
        .join(reader);
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| !p.to_string_lossy().contains("LICENSE"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|p| std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())))
        .collect()
}

/// What a campaign found.
#[derive(Debug, Default)]
pub struct Report {
    pub inputs: u64,
    pub accepted: u64,
    pub panics: Vec<(u64, String)>,
    pub slow: Vec<(u64, Duration)>,
    pub slowest: Duration,
    pub elapsed: Duration,
}

/// Runs `inputs` inputs (indices `0..inputs`) of one reader.
pub fn campaign(reader: &str, seed: u64, inputs: u64, hang: Duration) -> Report {
    let corpus = corpus(reader);
    assert!(!corpus.is_empty(), "no seed corpus for {reader}");
    let mut report = Report::default();
    let start = Instant::now();
    let hook = panic::take_hook();
    panic::set_hook(Box::new(|_| {}));
    for index in 0..inputs {
        let data = input(reader, &corpus, seed, index);
        let t = Instant::now();
        let result = panic::catch_unwind(AssertUnwindSafe(|| run_reader(reader, &data)));
        let dt = t.elapsed();
        report.slowest = report.slowest.max(dt);
        if dt > hang {
            report.slow.push((index, dt));
        }
        match result {
            Ok(ok) => report.accepted += ok as u64,
            Err(e) => {
                let msg = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                report.panics.push((index, msg));
            }
        }
        report.inputs += 1;
    }
    panic::set_hook(hook);
    report.elapsed = start.elapsed();
    report
}

/// Peak resident memory of this process (Linux `VmHWM`), MiB.
pub fn peak_rss_mib() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}
