//! Raster world formats: PNG (P² Explore, IPA), PGM and ROS map_server YAML.

use std::path::Path;

use p2x_core::{Cell, Grid};

use super::LoadError;

/// An 8-bit grayscale image with a flag for whether it came from colour data.
#[derive(Debug, Clone)]
pub struct GrayImage {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Row-major gray values.
    pub pixels: Vec<u8>,
    /// The pixels carry colour (channels that differ) or transparency; a
    /// palette or RGB image of opaque greys does not.
    pub was_colour: bool,
}

/// Decode a PNG of any colour type and bit depth to 8-bit gray
/// (luma for colour; fully transparent pixels read as 0).
pub fn decode_png(path: &Path, bytes: &[u8]) -> Result<GrayImage, LoadError> {
    let bad = |e: png::DecodingError| LoadError::Decode { path: path.to_path_buf(), reason: e.to_string() };
    let mut decoder = png::Decoder::new(bytes);
    decoder.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = decoder.read_info().map_err(bad)?;
    let mut buf = vec![0u8; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(bad)?;
    let (w, h) = (info.width, info.height);
    let channels = info.color_type.samples();
    let mut pixels = Vec::with_capacity(w as usize * h as usize);
    // colour or alpha in the pixels themselves: a palette image whose
    // entries are all grey and opaque (expanded to RGB here) is grey
    let mut colour = false;
    for row in buf.chunks(info.line_size).take(h as usize) {
        for px in row.chunks(channels).take(w as usize) {
            let gray = match channels {
                1 => px[0],
                2 => {
                    colour |= px[1] != 255;
                    if px[1] == 0 {
                        0
                    } else {
                        px[0]
                    }
                }
                _ => {
                    let alpha = if channels == 4 { px[3] } else { 255 };
                    colour |= alpha != 255 || px[0] != px[1] || px[1] != px[2];
                    if alpha == 0 {
                        0
                    } else {
                        ((299 * px[0] as u32 + 587 * px[1] as u32 + 114 * px[2] as u32 + 500) / 1000) as u8
                    }
                }
            };
            pixels.push(gray);
        }
    }
    if pixels.len() != w as usize * h as usize {
        return Err(LoadError::Decode {
            path: path.to_path_buf(),
            reason: "image data shorter than its header says".into(),
        });
    }
    Ok(GrayImage { width: w, height: h, pixels, was_colour: colour })
}

/// Largest PGM accepted, in pixels (a header may claim anything).
pub const MAX_PGM_PIXELS: u64 = 1 << 31;

/// Decode a binary (P5) or ASCII (P2) PGM; 16-bit values are scaled to 8 bits.
pub fn decode_pgm(path: &Path, bytes: &[u8]) -> Result<GrayImage, LoadError> {
    let bad = |reason: &str| LoadError::Decode { path: path.to_path_buf(), reason: reason.to_string() };
    let mut pos = 0usize;
    let mut token = || -> Option<String> {
        loop {
            while pos < bytes.len() && bytes[pos].is_ascii_whitespace() {
                pos += 1;
            }
            if pos < bytes.len() && bytes[pos] == b'#' {
                while pos < bytes.len() && bytes[pos] != b'\n' {
                    pos += 1;
                }
                continue;
            }
            break;
        }
        let start = pos;
        while pos < bytes.len() && !bytes[pos].is_ascii_whitespace() {
            pos += 1;
        }
        (pos > start).then(|| String::from_utf8_lossy(&bytes[start..pos]).into_owned())
    };
    let magic = token().ok_or_else(|| bad("empty file"))?;
    let mut num = |what: &str| -> Result<u32, LoadError> {
        token().and_then(|t| t.parse().ok()).ok_or_else(|| bad(&format!("bad PGM header: {what}")))
    };
    let (w, h, maxval) = (num("width")?, num("height")?, num("maxval")?);
    if w == 0 || h == 0 || maxval == 0 || maxval > 65535 {
        return Err(bad("bad PGM header values"));
    }
    let n64 = u64::from(w) * u64::from(h);
    if n64 > MAX_PGM_PIXELS {
        return Err(bad(&format!("PGM of {w}x{h} pixels is over the limit of {MAX_PGM_PIXELS}")));
    }
    let n = n64 as usize;
    let scale = |v: u32| ((v.min(maxval) as u64 * 255 + maxval as u64 / 2) / maxval as u64) as u8;
    let pixels = match magic.as_str() {
        "P5" => {
            let data = &bytes[(pos + 1).min(bytes.len())..];
            let bpp = if maxval > 255 { 2 } else { 1 };
            if data.len() < n * bpp {
                return Err(bad("PGM pixel data is truncated"));
            }
            (0..n)
                .map(|i| {
                    let v = if bpp == 2 {
                        u16::from_be_bytes([data[2 * i], data[2 * i + 1]]) as u32
                    } else {
                        data[i] as u32
                    };
                    scale(v)
                })
                .collect()
        }
        "P2" => {
            let mut out = Vec::with_capacity(n.min(bytes.len() / 2 + 1)); // ≥ 2 bytes a pixel
            for _ in 0..n {
                out.push(scale(num("pixel")?));
            }
            out
        }
        _ => return Err(bad("not a PGM (expected P5 or P2)")),
    };
    Ok(GrayImage { width: w, height: h, pixels, was_colour: false })
}

/// P² Explore thresholds: > 200 free, < 10 occupied, anything else unknown.
pub fn classify_p2(v: u8) -> Cell {
    if v > 200 {
        Cell::Free
    } else if v < 10 {
        Cell::Occupied
    } else {
        Cell::Unknown
    }
}

/// IPA thresholds: ≥ 250 free, anything else occupied.
pub fn classify_ipa(v: u8) -> Cell {
    if v >= 250 {
        Cell::Free
    } else {
        Cell::Occupied
    }
}

/// A grid from a gray image and a per-pixel classifier.
pub fn image_to_grid(
    path: &Path,
    img: &GrayImage,
    res_m: f64,
    classify: impl Fn(u8) -> Cell,
) -> Result<Grid, LoadError> {
    let cells = img.pixels.iter().map(|&v| classify(v)).collect();
    Grid::from_cells(img.width, img.height, res_m, cells)
        .map_err(|e| LoadError::Decode { path: path.to_path_buf(), reason: e.to_string() })
}

/// Guess whether a PNG is a P² Explore map (true) or an IPA map (false).
///
/// Colour or alpha data means IPA. A gray image whose pixels are (almost) all
/// black, white or one mid "unknown" band of at most a few levels is P²
/// Explore; antialiased maps with many gray levels are IPA.
pub fn looks_like_p2explore(img: &GrayImage) -> bool {
    if img.was_colour {
        return false;
    }
    let mut hist = [0u64; 256];
    for &v in &img.pixels {
        hist[v as usize] += 1;
    }
    let distinct = hist.iter().filter(|&&n| n > 0).count();
    distinct <= 4
}

/// ROS map_server metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct RosMapMeta {
    /// Image path as written in the YAML (relative to the YAML's folder).
    pub image: String,
    /// Metres per pixel.
    pub resolution_m: f64,
    /// Pose (x, y, yaw) of the lower-left pixel.
    pub origin: [f64; 3],
    /// Whether white means occupied.
    pub negate: bool,
    /// Occupancy probability above which a pixel is occupied.
    pub occupied_thresh: f64,
    /// Occupancy probability below which a pixel is free.
    pub free_thresh: f64,
}

impl Default for RosMapMeta {
    fn default() -> Self {
        Self {
            image: String::new(),
            resolution_m: 0.05,
            origin: [0.0; 3],
            negate: false,
            occupied_thresh: 0.65,
            free_thresh: 0.196,
        }
    }
}

/// Parse the flat `key: value` YAML that map_server writes.
pub fn parse_ros_yaml(path: &Path, text: &str) -> Result<RosMapMeta, LoadError> {
    let bad = |reason: String| LoadError::Decode { path: path.to_path_buf(), reason };
    let mut meta = RosMapMeta::default();
    let mut have_image = false;
    let mut have_res = false;
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        let Some((key, value)) = line.split_once(':') else { continue };
        let value = value.trim().trim_matches(|c| c == '"' || c == '\'');
        let float = |v: &str| v.trim().parse::<f64>().map_err(|_| bad(format!("bad number for `{}`: {v}", key.trim())));
        match key.trim() {
            "image" => {
                meta.image = value.to_string();
                have_image = true;
            }
            "resolution" => {
                meta.resolution_m = float(value)?;
                have_res = true;
            }
            "origin" => {
                let parts: Vec<&str> = value.trim_matches(|c| c == '[' || c == ']').split(',').collect();
                if parts.len() != 3 {
                    return Err(bad(format!("origin must be [x, y, yaw], got {value}")));
                }
                for (k, p) in parts.iter().enumerate() {
                    meta.origin[k] = float(p)?;
                }
            }
            "negate" => meta.negate = matches!(value, "1" | "true" | "True"),
            "occupied_thresh" => meta.occupied_thresh = float(value)?,
            "free_thresh" => meta.free_thresh = float(value)?,
            _ => {}
        }
    }
    if !have_image || meta.image.is_empty() {
        return Err(bad("no `image:` key".into()));
    }
    if !(have_res && meta.resolution_m > 0.0 && meta.resolution_m.is_finite()) {
        return Err(bad("missing or non-positive `resolution:`".into()));
    }
    Ok(meta)
}

/// map_server's trinary rule: p = (255 − v)/255 (or v/255 when negated);
/// p > occupied_thresh occupied, p < free_thresh free, else unknown.
pub fn classify_ros(meta: &RosMapMeta) -> impl Fn(u8) -> Cell + '_ {
    move |v| {
        let p = if meta.negate { v as f64 / 255.0 } else { (255.0 - v as f64) / 255.0 };
        if p > meta.occupied_thresh {
            Cell::Occupied
        } else if p < meta.free_thresh {
            Cell::Free
        } else {
            Cell::Unknown
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pgm_binary_and_ascii() {
        let p = Path::new("x.pgm");
        let img = decode_pgm(p, b"P5\n# c\n2 1\n255\n\x00\xfe").unwrap();
        assert_eq!(img.pixels, vec![0, 254]);
        let img = decode_pgm(p, b"P2 2 1 15 0 15").unwrap();
        assert_eq!(img.pixels, vec![0, 255]);
        assert!(decode_pgm(p, b"P5\n2 2\n255\n\x00").is_err());
        assert!(decode_pgm(p, b"P6\n2 2\n255\n").is_err());
        // a header that claims 4e9 x 4e9 pixels is an error, not a panic
        assert!(decode_pgm(p, b"P5\n4000000000 4000000000\n255\n\x00").is_err());
        assert!(decode_pgm(p, b"P2\n4000000000 4000000000\n255\n0 0").is_err());
        assert!(decode_pgm(p, b"P2\n40000 40000\n255\n0 0").is_err());
    }

    #[test]
    fn ros_yaml_and_thresholds() {
        let p = Path::new("m.yaml");
        let m = parse_ros_yaml(p, "image: map.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n").unwrap();
        assert_eq!(m.image, "map.pgm");
        assert_eq!(m.origin, [-1.0, 2.0, 0.0]);
        let f = classify_ros(&m);
        assert_eq!((f(254), f(0), f(205)), (Cell::Free, Cell::Occupied, Cell::Unknown));
        assert!(parse_ros_yaml(p, "resolution: 0.05\n").is_err());
        assert!(parse_ros_yaml(p, "image: a.pgm\nresolution: abc\n").is_err());
    }

    /// A 3×1 palette PNG whose entries are `palette` (RGB), pixels 0, 1, 2.
    fn palette_png(palette: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, 3, 1);
        enc.set_color(png::ColorType::Indexed);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_palette(palette.to_vec());
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[0, 1, 2]).unwrap();
        w.finish().unwrap();
        out
    }

    #[test]
    fn a_palette_of_greys_reads_as_a_grey_p2explore_map() {
        let p = Path::new("scene.png");
        // the P² Explore levels 0 / 102 / 255 stored as a palette image
        let img = decode_png(p, &palette_png(&[0, 0, 0, 102, 102, 102, 255, 255, 255])).unwrap();
        assert_eq!(img.pixels, vec![0, 102, 255]);
        assert!(!img.was_colour && looks_like_p2explore(&img));
        let cells: Vec<Cell> = img.pixels.iter().map(|&v| classify_p2(v)).collect();
        assert_eq!(cells, vec![Cell::Occupied, Cell::Unknown, Cell::Free]);
        // a palette with a real colour is colour
        let red = decode_png(p, &palette_png(&[0, 0, 0, 200, 10, 10, 255, 255, 255])).unwrap();
        assert!(red.was_colour && !looks_like_p2explore(&red));
    }
}
