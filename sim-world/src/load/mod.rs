//! Loading worlds from every supported file format, with clear errors that
//! name the file.
//!
//! Format detection (when none is given): `.json` HouseExpo, `.txt` R2V,
//! `.yaml`/`.yml` ROS map_server, `.pgm` bare PGM with map_server defaults,
//! `.png` P² Explore or IPA — IPA when any folder on the path has "ipa" in its
//! name or the image has colour or more than four gray levels, else P² Explore.

mod raster;
mod vector;

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::world::{pad_unknown, resample, World, WorldFormat};
pub use raster::{classify_ipa, classify_p2, decode_pgm, decode_png, parse_ros_yaml, GrayImage, RosMapMeta};

/// Why a world could not be loaded. Every variant names the file.
#[derive(Debug, Error)]
pub enum LoadError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The file was read but its content is not a valid world.
    #[error("{}: {reason}", path.display())]
    Decode {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The format could not be told from the name.
    #[error("{}: unknown world format (use .png, .pgm, .yaml, .json or .txt, or name the format)", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// A ROS YAML names an image that cannot be read.
    #[error("{}: image `{}` it points to cannot be read: {source}", yaml.display(), image.display())]
    MissingImage {
        /// The YAML file.
        yaml: PathBuf,
        /// The image path it names.
        image: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

fn read(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })
}

fn text(path: &Path, bytes: Vec<u8>) -> Result<String, LoadError> {
    String::from_utf8(bytes)
        .map_err(|_| LoadError::Decode { path: path.to_path_buf(), reason: "not UTF-8 text".into() })
}

/// The format a file name suggests (PNG needs its content; see module docs).
fn format_from_name(path: &Path) -> Option<WorldFormat> {
    let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
    match ext.as_str() {
        "json" => Some(WorldFormat::HouseExpo),
        "txt" => Some(WorldFormat::R2v),
        "yaml" | "yml" => Some(WorldFormat::RosYaml),
        "pgm" => Some(WorldFormat::Pgm),
        _ => None,
    }
}

fn path_says_ipa(path: &Path) -> bool {
    path.parent()
        .is_some_and(|p| p.components().any(|c| c.as_os_str().to_string_lossy().to_ascii_lowercase().contains("ipa")))
}

/// Load a world file and resample it to `target_res_m`; `format` overrides
/// detection. The result has a one-cell unknown border.
pub fn load_world(path: &Path, target_res_m: f64, format: Option<WorldFormat>) -> Result<World, LoadError> {
    if !(target_res_m.is_finite() && target_res_m > 0.0) {
        return Err(LoadError::Decode {
            path: path.to_path_buf(),
            reason: format!("bad target resolution {target_res_m}"),
        });
    }
    let is_png = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let format = match format.or_else(|| format_from_name(path)) {
        Some(f) => f,
        None if is_png => {
            let bytes = read(path)?;
            let img = decode_png(path, &bytes)?;
            let f = if path_says_ipa(path) || !raster::looks_like_p2explore(&img) {
                WorldFormat::Ipa
            } else {
                WorldFormat::P2Explore
            };
            return raster_world(path, f, &img, target_res_m);
        }
        None => return Err(LoadError::UnknownFormat { path: path.to_path_buf() }),
    };
    match format {
        WorldFormat::HouseExpo => vector::load_houseexpo(path, &text(path, read(path)?)?, target_res_m),
        WorldFormat::R2v => vector::load_r2v(path, &text(path, read(path)?)?, target_res_m),
        WorldFormat::P2Explore | WorldFormat::Ipa | WorldFormat::Pgm => {
            let bytes = read(path)?;
            let img = if bytes.starts_with(b"\x89PNG") { decode_png(path, &bytes)? } else { decode_pgm(path, &bytes)? };
            raster_world(path, format, &img, target_res_m)
        }
        WorldFormat::RosYaml => {
            let meta = parse_ros_yaml(path, &text(path, read(path)?)?)?;
            let image = path.parent().unwrap_or(Path::new(".")).join(&meta.image);
            let bytes = std::fs::read(&image).map_err(|source| LoadError::MissingImage {
                yaml: path.to_path_buf(),
                image: image.clone(),
                source,
            })?;
            let img =
                if bytes.starts_with(b"\x89PNG") { decode_png(&image, &bytes)? } else { decode_pgm(&image, &bytes)? };
            let grid = raster::image_to_grid(&image, &img, meta.resolution_m, raster::classify_ros(&meta))?;
            Ok(finish_raster(path, format, grid, meta.resolution_m, target_res_m))
        }
    }
}

fn raster_world(path: &Path, format: WorldFormat, img: &GrayImage, target_res_m: f64) -> Result<World, LoadError> {
    let (res, grid) = match format {
        WorldFormat::P2Explore => (0.2, raster::image_to_grid(path, img, 0.2, classify_p2)?),
        WorldFormat::Ipa => (0.05, raster::image_to_grid(path, img, 0.05, classify_ipa)?),
        _ => {
            let meta = RosMapMeta::default();
            (meta.resolution_m, raster::image_to_grid(path, img, meta.resolution_m, raster::classify_ros(&meta))?)
        }
    };
    Ok(finish_raster(path, format, grid, res, target_res_m))
}

fn finish_raster(path: &Path, format: WorldFormat, grid: p2x_core::Grid, native_res: f64, target_res_m: f64) -> World {
    let name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let grid = pad_unknown(&resample(&grid, target_res_m), 1);
    World { name, format: Some(format), grid, native_m_per_px: native_res, native_origin_m: (0.0, 0.0) }
}
