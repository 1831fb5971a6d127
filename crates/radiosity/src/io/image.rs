//! Linear-radiance images and their files.
//!
//! [`Image`] holds linear RGB radiance, row 0 at the top. [`Image::write`] picks the format from
//! the extension (case-insensitive, see [`ImageFormat`]):
//!
//! - `.png`: display image, 8-bit sRGB. Radiance is scaled by the exposure `2^EV`, mapped by a
//!   [`Tonemap`] per channel, clamped to [0, 1] and encoded with the sRGB transfer curve. With no
//!   exposure given, EV comes from the image itself (Reinhard, Stark, Shirley & Ferwerda 2002,
//!   "Photographic tone reproduction for digital images": the log-average luminance maps to the
//!   key 0.18; see [`auto_exposure`]). Tone curves: `Linear` (clamp), `Reinhard` (x / (1 + x),
//!   2002), `Aces` (Narkowicz 2015, "ACES filmic tone mapping curve", fitted rational curve).
//! - `.exr`: OpenEXR, 32-bit float RGB (lossless, via the `exr` crate).
//! - `.hdr`: Radiance RGBE (Ward 1991), new-style run-length encoded scanlines (flat ones when the
//!   width is below 8 or above 32767), `-Y H +X W` orientation. 8-bit mantissas share one
//!   exponent: about 0.4 % precision relative to the brightest channel of each pixel; negative
//!   values and NaN are stored as 0.
//! - `.pfm`: portable float map, little-endian (scale -1), rows bottom to top, exact f32.
//!
//! Every write is atomic ([`crate::io::write_atomic`]). [`Image::read`] reads all four formats
//! back (the PNG reader undoes the sRGB curve only, not exposure or tone curve), so tests can
//! round-trip; the HDR reader handles flat and new-style RLE scanlines in the `-Y H +X W`
//! orientation only.
//!
//! Cost: O(pixels) for every format.

use crate::error::{Error, Result};
use crate::io::write_atomic;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;

/// Rec. 709 / sRGB luminance weights.
const LUMA: [f32; 3] = [0.2126, 0.7152, 0.0722];

/// The key value the log-average luminance is mapped to by automatic exposure.
pub const AUTO_KEY: f64 = 0.18;

/// A linear RGB radiance image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `width * height` pixels, linear RGB radiance.
    pub data: Vec<[f32; 3]>,
}

/// Image file formats, chosen by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// `.png`: tone-mapped 8-bit sRGB.
    Png,
    /// `.exr`: OpenEXR float RGB.
    Exr,
    /// `.hdr`: Radiance RGBE.
    Hdr,
    /// `.pfm`: portable float map.
    Pfm,
}

/// Valid image extensions, for messages.
pub const IMAGE_EXTENSIONS: &str = "png, exr, hdr, pfm";

impl ImageFormat {
    /// The format named by the extension of `path`.
    pub fn from_path(path: &Path) -> Result<ImageFormat> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "png" => Ok(ImageFormat::Png),
            "exr" => Ok(ImageFormat::Exr),
            "hdr" => Ok(ImageFormat::Hdr),
            "pfm" => Ok(ImageFormat::Pfm),
            _ => Err(Error::UnknownName {
                kind: "image format (file extension)",
                name: if ext.is_empty() {
                    path.display().to_string()
                } else {
                    ext
                },
                valid: IMAGE_EXTENSIONS.into(),
            }),
        }
    }
}

/// Tone curve applied per channel after exposure, before the sRGB curve.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tonemap {
    /// Clamp to [0, 1].
    Linear,
    /// x / (1 + x) (Reinhard et al. 2002, global operator without white point).
    Reinhard,
    /// Narkowicz's 2015 fit of the ACES filmic curve.
    #[default]
    Aces,
}

impl Tonemap {
    /// Valid names, for messages.
    pub const NAMES: &'static str = "linear, reinhard, aces";

    /// The curve by name (case-insensitive).
    pub fn from_name(name: &str) -> Result<Tonemap> {
        match name.to_ascii_lowercase().as_str() {
            "linear" => Ok(Tonemap::Linear),
            "reinhard" => Ok(Tonemap::Reinhard),
            "aces" => Ok(Tonemap::Aces),
            _ => Err(Error::UnknownName {
                kind: "tone map",
                name: name.into(),
                valid: Self::NAMES.into(),
            }),
        }
    }

    /// Maps an exposed linear value to a display value in [0, 1]; monotone non-decreasing,
    /// 0 at 0; NaN and negative values give 0.
    pub fn apply(self, x: f32) -> f32 {
        if x.is_nan() || x <= 0.0 {
            return 0.0;
        }
        let y = match self {
            Tonemap::Linear => x,
            Tonemap::Reinhard => {
                if x.is_infinite() {
                    1.0
                } else {
                    x / (1.0 + x)
                }
            }
            Tonemap::Aces => {
                if x > 1e4 {
                    // The rational curve tends to 2.51 / 2.43 > 1: clamped anyway.
                    1.0
                } else {
                    (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)
                }
            }
        };
        y.clamp(0.0, 1.0)
    }
}

/// How linear radiance becomes display colour (PNG, PLY colours).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Display {
    /// Exposure in EV (radiance is multiplied by 2^EV); `None`: automatic
    /// ([`auto_exposure`]).
    pub exposure: Option<f64>,
    /// Tone curve.
    pub tonemap: Tonemap,
}

impl Display {
    /// The exposure in EV for these pixels: the given one, or the automatic one.
    pub fn ev(&self, pixels: &[[f32; 3]]) -> f64 {
        self.exposure.unwrap_or_else(|| auto_exposure(pixels))
    }

    /// Display colour of one linear pixel at exposure `ev`: exposure, tone curve, sRGB, 8 bit.
    pub fn to_srgb8(&self, rgb: [f32; 3], ev: f64) -> [u8; 3] {
        let scale = 2f64.powf(ev) as f32;
        rgb.map(|c| {
            let t = self.tonemap.apply(c * scale);
            (srgb_encode(t) * 255.0 + 0.5).floor().clamp(0.0, 255.0) as u8
        })
    }

    /// Display colours of all pixels (exposure resolved over them).
    pub fn encode(&self, pixels: &[[f32; 3]]) -> Vec<[u8; 3]> {
        let ev = self.ev(pixels);
        pixels.iter().map(|p| self.to_srgb8(*p, ev)).collect()
    }
}

/// Luminance of a linear RGB value.
pub fn luminance(rgb: [f32; 3]) -> f32 {
    LUMA[0] * rgb[0] + LUMA[1] * rgb[1] + LUMA[2] * rgb[2]
}

/// Automatic exposure (EV) of Reinhard et al. 2002: `log2(0.18 / L_avg)` with
/// `L_avg = exp(mean(ln L))` over the pixels of positive finite luminance (black background
/// pixels would drag the log mean to minus infinity, so they are left out). 0 when no pixel is
/// lit.
pub fn auto_exposure(pixels: &[[f32; 3]]) -> f64 {
    auto_exposure_weighted(pixels.iter().map(|p| (*p, 1.0)))
}

/// [`auto_exposure`] with a weight per value (e.g. element areas), as `(rgb, weight)` pairs.
pub fn auto_exposure_weighted(values: impl Iterator<Item = ([f32; 3], f64)>) -> f64 {
    let (mut sum, mut wsum) = (0.0f64, 0.0f64);
    for (rgb, w) in values {
        let l = luminance(rgb) as f64;
        if l > 0.0 && l.is_finite() && w > 0.0 {
            sum += w * l.ln();
            wsum += w;
        }
    }
    if wsum > 0.0 {
        (AUTO_KEY / (sum / wsum).exp()).log2()
    } else {
        0.0
    }
}

/// The sRGB transfer curve (linear [0, 1] to encoded [0, 1]).
pub fn srgb_encode(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Inverse of [`srgb_encode`].
pub fn srgb_decode(y: f32) -> f32 {
    let y = y.clamp(0.0, 1.0);
    if y <= 0.040_45 {
        y / 12.92
    } else {
        ((y + 0.055) / 1.055).powf(2.4)
    }
}

impl Image {
    /// A black image.
    pub fn new(width: usize, height: usize) -> Image {
        Image {
            width,
            height,
            data: vec![[0.0; 3]; width * height],
        }
    }

    /// An image from its pixels (row-major, top row first).
    pub fn from_data(width: usize, height: usize, data: Vec<[f32; 3]>) -> Result<Image> {
        if data.len() != width * height {
            return Err(Error::InvalidArgument(format!(
                "image of {width}x{height} needs {} pixels, got {}",
                width * height,
                data.len()
            )));
        }
        Ok(Image {
            width,
            height,
            data,
        })
    }

    /// The pixel at column `x`, row `y` (row 0 at the top).
    #[inline]
    pub fn get(&self, x: usize, y: usize) -> [f32; 3] {
        self.data[y * self.width + x]
    }

    /// Mean of every channel over all pixels.
    pub fn mean(&self) -> [f64; 3] {
        let mut s = [0.0f64; 3];
        for p in &self.data {
            for c in 0..3 {
                s[c] += p[c] as f64;
            }
        }
        let n = self.data.len().max(1) as f64;
        s.map(|v| v / n)
    }

    /// Writes the image in the format of the extension of `path` (atomically). `display` is used
    /// by `.png` only.
    pub fn write(&self, path: &Path, display: &Display) -> Result<()> {
        let format = ImageFormat::from_path(path)?;
        if self.width == 0 || self.height == 0 || self.data.len() != self.width * self.height {
            return Err(Error::Write {
                path: path.to_path_buf(),
                message: format!(
                    "invalid image: {}x{} with {} pixels",
                    self.width,
                    self.height,
                    self.data.len()
                ),
            });
        }
        match format {
            ImageFormat::Png => self.write_png(path, display),
            ImageFormat::Exr => self.write_exr(path),
            ImageFormat::Hdr => write_atomic(path, |w| self.encode_hdr(w)),
            ImageFormat::Pfm => write_atomic(path, |w| self.encode_pfm(w)),
        }
    }

    /// Reads an image in the format of the extension of `path`.
    pub fn read(path: &Path) -> Result<Image> {
        let format = ImageFormat::from_path(path)?;
        let io = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        let parse = |message: String| Error::parse(path.display().to_string(), 0, message);
        let file = File::open(path).map_err(io)?;
        let mut r = BufReader::new(file);
        match format {
            ImageFormat::Png => {
                let img = image::load(r, image::ImageFormat::Png)
                    .map_err(|e| parse(e.to_string()))?
                    .to_rgb8();
                let (w, h) = (img.width() as usize, img.height() as usize);
                let data = img
                    .pixels()
                    .map(|p| p.0.map(|c| srgb_decode(c as f32 / 255.0)))
                    .collect();
                Ok(Image {
                    width: w,
                    height: h,
                    data,
                })
            }
            ImageFormat::Exr => read_exr(r).map_err(parse),
            ImageFormat::Hdr => decode_hdr(&mut r).map_err(|e| match e {
                Decode::Io(e) => io(e),
                Decode::Format(m) => parse(m),
            }),
            ImageFormat::Pfm => decode_pfm(&mut r).map_err(|e| match e {
                Decode::Io(e) => io(e),
                Decode::Format(m) => parse(m),
            }),
        }
    }

    fn write_png(&self, path: &Path, display: &Display) -> Result<()> {
        use image::ImageEncoder;
        let (w, h) = dims_u32(path, self.width, self.height)?;
        let bytes: Vec<u8> = display.encode(&self.data).into_iter().flatten().collect();
        write_atomic(path, |out| {
            image::codecs::png::PngEncoder::new(out).write_image(
                &bytes,
                w,
                h,
                image::ExtendedColorType::Rgb8,
            )
        })
    }

    fn write_exr(&self, path: &Path) -> Result<()> {
        use exr::prelude::{Image as ExrImage, SpecificChannels, Vec2, WritableImage};
        let width = self.width;
        let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
            let p = self.data[y * width + x];
            (p[0], p[1], p[2])
        });
        let img = ExrImage::from_channels((self.width, self.height), channels);
        write_atomic(path, |w| img.write().to_buffered(w))
    }

    /// Radiance RGBE bytes.
    fn encode_hdr(&self, w: &mut impl Write) -> std::io::Result<()> {
        write!(
            w,
            "#?RADIANCE\n# radiosity\nFORMAT=32-bit_rle_rgbe\n\n-Y {} +X {}\n",
            self.height, self.width
        )?;
        let rle = (8..=0x7fff).contains(&self.width);
        let mut planes: Vec<Vec<u8>> = (0..4).map(|_| Vec::with_capacity(self.width)).collect();
        let mut out = Vec::with_capacity(self.width * 4 + 16);
        for row in self.data.chunks_exact(self.width) {
            out.clear();
            if rle {
                for p in &mut planes {
                    p.clear();
                }
                for px in row {
                    let e = rgbe_encode(*px);
                    for c in 0..4 {
                        planes[c].push(e[c]);
                    }
                }
                out.extend_from_slice(&[2, 2, (self.width >> 8) as u8, self.width as u8]);
                for p in &planes {
                    rle_encode(p, &mut out);
                }
            } else {
                for px in row {
                    out.extend_from_slice(&rgbe_encode(*px));
                }
            }
            w.write_all(&out)?;
        }
        Ok(())
    }

    /// Portable float map bytes (little-endian, bottom row first).
    fn encode_pfm(&self, w: &mut impl Write) -> std::io::Result<()> {
        write!(w, "PF\n{} {}\n-1.0\n", self.width, self.height)?;
        let mut buf = Vec::with_capacity(self.width * 12);
        for row in self.data.chunks_exact(self.width).rev() {
            buf.clear();
            for px in row {
                for c in px {
                    buf.extend_from_slice(&c.to_le_bytes());
                }
            }
            w.write_all(&buf)?;
        }
        Ok(())
    }
}

fn dims_u32(path: &Path, w: usize, h: usize) -> Result<(u32, u32)> {
    match (u32::try_from(w), u32::try_from(h)) {
        (Ok(w), Ok(h)) => Ok((w, h)),
        _ => Err(Error::Write {
            path: path.to_path_buf(),
            message: format!("image of {w}x{h} is too large for PNG"),
        }),
    }
}

fn read_exr(r: BufReader<File>) -> std::result::Result<Image, String> {
    use exr::prelude::*;
    let img = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgb_channels(
            |res: Vec2<usize>, _: &RgbChannels| super::image::Image::new(res.width(), res.height()),
            |img: &mut super::image::Image, pos: Vec2<usize>, (r, g, b): (f32, f32, f32)| {
                let w = img.width;
                img.data[pos.y() * w + pos.x()] = [r, g, b];
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(r)
        .map_err(|e| e.to_string())?;
    Ok(img.layer_data.channel_data.pixels)
}

enum Decode {
    Io(std::io::Error),
    Format(String),
}

impl From<std::io::Error> for Decode {
    fn from(e: std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            Decode::Format("file ends before all pixels".into())
        } else {
            Decode::Io(e)
        }
    }
}

/// RGBE of a linear pixel (Ward's encoding: shared exponent, truncated 8-bit mantissas).
fn rgbe_encode(rgb: [f32; 3]) -> [u8; 4] {
    let c = rgb.map(|v| if v.is_finite() && v > 0.0 { v } else { 0.0 });
    let v = c[0].max(c[1]).max(c[2]);
    if v < 1e-32 {
        return [0; 4];
    }
    // v = m * 2^e with m in [0.5, 1).
    let e = v.log2().floor() as i32 + 1;
    let e = e.clamp(-127, 128);
    let scale = 256.0 / 2f32.powi(e);
    let m = c.map(|x| (x * scale).min(255.0) as u8);
    [m[0], m[1], m[2], (e + 128) as u8]
}

fn rgbe_decode(p: [u8; 4]) -> [f32; 3] {
    if p[3] == 0 {
        return [0.0; 3];
    }
    let f = 2f32.powi(p[3] as i32 - 128 - 8);
    [
        (p[0] as f32 + 0.5) * f,
        (p[1] as f32 + 0.5) * f,
        (p[2] as f32 + 0.5) * f,
    ]
}

/// New-style Radiance run-length encoding of one channel plane.
fn rle_encode(data: &[u8], out: &mut Vec<u8>) {
    const MIN_RUN: usize = 4;
    let run_at = |i: usize, limit: usize| {
        let mut r = 1;
        while i + r < data.len() && r < limit && data[i + r] == data[i] {
            r += 1;
        }
        r
    };
    let mut i = 0;
    while i < data.len() {
        let run = run_at(i, 127);
        if run >= MIN_RUN {
            out.push(128 + run as u8);
            out.push(data[i]);
            i += run;
            continue;
        }
        let start = i;
        while i < data.len() && i - start < 128 && run_at(i, MIN_RUN) < MIN_RUN {
            i += 1;
        }
        out.push((i - start) as u8);
        out.extend_from_slice(&data[start..i]);
    }
}

fn read_line(r: &mut impl BufRead) -> std::result::Result<String, Decode> {
    let mut line = Vec::new();
    r.read_until(b'\n', &mut line)?;
    if line.is_empty() {
        return Err(Decode::Format("unexpected end of header".into()));
    }
    if line.len() > 4096 {
        return Err(Decode::Format("header line too long".into()));
    }
    Ok(String::from_utf8_lossy(&line).trim_end().to_string())
}

fn decode_hdr(r: &mut impl BufRead) -> std::result::Result<Image, Decode> {
    let first = read_line(r)?;
    if !first.starts_with("#?") {
        return Err(Decode::Format(
            "not a Radiance HDR file (no #? line)".into(),
        ));
    }
    loop {
        let line = read_line(r)?;
        if line.is_empty() {
            break;
        }
        if let Some(f) = line.strip_prefix("FORMAT=") {
            if f != "32-bit_rle_rgbe" {
                return Err(Decode::Format(format!("unsupported HDR pixel format {f}")));
            }
        }
    }
    let res = read_line(r)?;
    let t: Vec<&str> = res.split_whitespace().collect();
    let (h, w) = match t.as_slice() {
        ["-Y", h, "+X", w] => match (h.parse::<usize>(), w.parse::<usize>()) {
            (Ok(h), Ok(w)) if w > 0 && h > 0 => (h, w),
            _ => return Err(Decode::Format(format!("bad resolution line '{res}'"))),
        },
        _ => {
            return Err(Decode::Format(format!(
                "unsupported resolution line '{res}' (only -Y H +X W)"
            )))
        }
    };
    if w.checked_mul(h).is_none_or(|n| n > 1 << 30) {
        return Err(Decode::Format(format!("image of {w}x{h} is too large")));
    }
    let mut img = Image::new(w, h);
    let mut planes = vec![vec![0u8; w]; 4];
    for y in 0..h {
        let mut head = [0u8; 4];
        r.read_exact(&mut head)?;
        let row = &mut img.data[y * w..(y + 1) * w];
        if head[0] == 2 && head[1] == 2 && head[2] < 128 && (8..=0x7fff).contains(&w) {
            let len = ((head[2] as usize) << 8) | head[3] as usize;
            if len != w {
                return Err(Decode::Format(format!(
                    "scanline {y}: length {len}, expected {w}"
                )));
            }
            for p in planes.iter_mut() {
                let mut x = 0;
                while x < w {
                    let mut b = [0u8; 1];
                    r.read_exact(&mut b)?;
                    let n = b[0] as usize;
                    if n > 128 {
                        let n = n - 128;
                        if x + n > w {
                            return Err(Decode::Format(format!("scanline {y}: run overflows")));
                        }
                        r.read_exact(&mut b)?;
                        p[x..x + n].fill(b[0]);
                        x += n;
                    } else {
                        if n == 0 || x + n > w {
                            return Err(Decode::Format(format!("scanline {y}: bad count")));
                        }
                        r.read_exact(&mut p[x..x + n])?;
                        x += n;
                    }
                }
            }
            for x in 0..w {
                row[x] = rgbe_decode([planes[0][x], planes[1][x], planes[2][x], planes[3][x]]);
            }
        } else {
            row[0] = rgbe_decode(head);
            for px in row.iter_mut().skip(1) {
                let mut p = [0u8; 4];
                r.read_exact(&mut p)?;
                *px = rgbe_decode(p);
            }
        }
    }
    Ok(img)
}

fn read_token(r: &mut impl BufRead) -> std::result::Result<String, Decode> {
    let mut tok = Vec::new();
    let mut b = [0u8; 1];
    loop {
        r.read_exact(&mut b)?;
        if b[0].is_ascii_whitespace() {
            if tok.is_empty() {
                continue;
            }
            return Ok(String::from_utf8_lossy(&tok).into_owned());
        }
        tok.push(b[0]);
        if tok.len() > 64 {
            return Err(Decode::Format("header token too long".into()));
        }
    }
}

fn decode_pfm(r: &mut impl BufRead) -> std::result::Result<Image, Decode> {
    let magic = read_token(r)?;
    let channels = match magic.as_str() {
        "PF" => 3,
        "Pf" => 1,
        _ => return Err(Decode::Format("not a PFM file (no PF/Pf)".into())),
    };
    let bad = |what: &str, t: &str| Decode::Format(format!("bad PFM {what} '{t}'"));
    let wt = read_token(r)?;
    let w: usize = wt.parse().map_err(|_| bad("width", &wt))?;
    let ht = read_token(r)?;
    let h: usize = ht.parse().map_err(|_| bad("height", &ht))?;
    let st = read_token(r)?;
    let scale: f32 = st.parse().map_err(|_| bad("scale", &st))?;
    if w == 0 || h == 0 || w.checked_mul(h).is_none_or(|n| n > 1 << 30) {
        return Err(Decode::Format(format!("bad PFM size {w}x{h}")));
    }
    if scale == 0.0 || scale.is_nan() {
        return Err(bad("scale", &st));
    }
    let little = scale < 0.0;
    let mut img = Image::new(w, h);
    let mut buf = vec![0u8; w * channels * 4];
    for y in (0..h).rev() {
        r.read_exact(&mut buf)?;
        for x in 0..w {
            let f = |c: usize| {
                let k = (x * channels + c) * 4;
                let b = [buf[k], buf[k + 1], buf[k + 2], buf[k + 3]];
                if little {
                    f32::from_le_bytes(b)
                } else {
                    f32::from_be_bytes(b)
                }
            };
            img.data[y * w + x] = if channels == 3 {
                [f(0), f(1), f(2)]
            } else {
                [f(0); 3]
            };
        }
    }
    Ok(img)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgbe_precision() {
        for &v in &[1e-6f32, 0.01, 0.5, 1.0, 3.7, 1234.5, 1e9] {
            let d = rgbe_decode(rgbe_encode([v, 0.5 * v, 0.25 * v]));
            for (c, want) in [v, 0.5 * v, 0.25 * v].into_iter().enumerate() {
                assert!((d[c] - want).abs() <= v / 128.0, "{v}: {d:?}");
            }
        }
        assert_eq!(rgbe_decode(rgbe_encode([0.0; 3])), [0.0; 3]);
        assert_eq!(rgbe_encode([-1.0, f32::NAN, 0.0]), [0; 4]);
    }

    #[test]
    fn rle_round_trip() {
        let data: Vec<u8> = (0..1000)
            .map(|i: u32| {
                if (i / 50).is_multiple_of(2) {
                    7
                } else {
                    (i * 37 % 251) as u8
                }
            })
            .collect();
        let mut out = Vec::new();
        rle_encode(&data, &mut out);
        assert!(out.len() < data.len());
        let mut back = Vec::new();
        let mut k = 0;
        while k < out.len() {
            let n = out[k] as usize;
            if n > 128 {
                back.extend(std::iter::repeat_n(out[k + 1], n - 128));
                k += 2;
            } else {
                back.extend_from_slice(&out[k + 1..k + 1 + n]);
                k += 1 + n;
            }
        }
        assert_eq!(back, data);
    }

    #[test]
    fn tone_curves_are_monotone_and_bounded() {
        for t in [Tonemap::Linear, Tonemap::Reinhard, Tonemap::Aces] {
            let mut prev = t.apply(0.0);
            assert_eq!(prev, 0.0);
            let mut x = 1e-6f32;
            while x < 1e6 {
                let y = t.apply(x);
                assert!(y >= prev, "{t:?} not monotone at {x}");
                assert!((0.0..=1.0).contains(&y));
                prev = y;
                x *= 1.05;
            }
            assert_eq!(t.apply(f32::INFINITY), 1.0);
            assert_eq!(t.apply(-1.0), 0.0);
        }
        // Reinhard maps 1 to 1/2.
        assert!((Tonemap::Reinhard.apply(1.0) - 0.5).abs() < 1e-7);
    }

    #[test]
    fn srgb_curve_inverts() {
        for k in 0..=255 {
            let y = k as f32 / 255.0;
            assert!((srgb_encode(srgb_decode(y)) - y).abs() < 1e-5);
        }
        // Mid grey 0.18 encodes to about 0.461.
        assert!((srgb_encode(0.18) - 0.461).abs() < 1e-3);
    }

    #[test]
    fn auto_exposure_maps_log_average_to_key() {
        // Log average of 0.5 and 2 is 1: EV = log2(0.18). Black pixels are ignored.
        let px = [[0.5; 3], [2.0; 3], [0.0; 3]];
        assert!((auto_exposure(&px) - 0.18f64.log2()).abs() < 1e-6);
        assert_eq!(auto_exposure(&[[0.0; 3]]), 0.0);
        // Uniform image: exposed luminance is exactly the key.
        let px = [[4.0; 3]; 10];
        let ev = auto_exposure(&px);
        assert!((4.0 * 2f64.powf(ev) - AUTO_KEY).abs() < 1e-6);
    }

    #[test]
    fn unknown_extension_lists_valid_ones() {
        let e = ImageFormat::from_path(Path::new("out.jpg")).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("jpg") && msg.contains(IMAGE_EXTENSIONS),
            "{msg}"
        );
        assert_eq!(
            ImageFormat::from_path(Path::new("A.EXR")).unwrap(),
            ImageFormat::Exr
        );
    }
}
