//! TSPLIB instances (TSP and ATSP; `EXPLICIT` weights in the common matrix
//! formats, and `EUC_2D` coordinates with TSPLIB's rounding to the nearest
//! integer), so the solver can be checked against published optima.

use thiserror::Error;

use crate::tsp::CostMatrix;

/// Why a TSPLIB text could not be read.
#[derive(Debug, Error, PartialEq)]
pub enum TsplibError {
    /// A required header is missing or has a bad value.
    #[error("bad or missing header `{0}`")]
    Header(String),
    /// The weight type or format is not supported.
    #[error("unsupported {0}")]
    Unsupported(String),
    /// The data section is short or holds a bad number.
    #[error("data section: {0}")]
    Data(String),
}

/// A parsed instance.
#[derive(Debug, Clone, PartialEq)]
pub struct TsplibInstance {
    /// `NAME`.
    pub name: String,
    /// Whether `TYPE` is ATSP.
    pub asymmetric: bool,
    /// Edge costs.
    pub costs: CostMatrix,
}

/// Parse a TSPLIB text.
pub fn parse_tsplib(text: &str) -> Result<TsplibInstance, TsplibError> {
    let mut name = String::new();
    let mut kind = String::new();
    let mut dim = 0usize;
    let mut weight_type = String::new();
    let mut weight_format = String::from("FULL_MATRIX");
    let mut section = "";
    let mut numbers: Vec<f64> = Vec::new();
    for line in text.lines() {
        let line = line.trim();
        if line.is_empty() || line == "EOF" {
            continue;
        }
        if let Some((key, value)) = line.split_once(':') {
            let (key, value) = (key.trim(), value.trim());
            if key.chars().all(|c| c.is_ascii_uppercase() || c == '_') && !key.is_empty() {
                match key {
                    "NAME" => name = value.to_string(),
                    "TYPE" => kind = value.to_string(),
                    "DIMENSION" => dim = value.parse().map_err(|_| TsplibError::Header("DIMENSION".into()))?,
                    "EDGE_WEIGHT_TYPE" => weight_type = value.to_string(),
                    "EDGE_WEIGHT_FORMAT" => weight_format = value.to_string(),
                    _ => {}
                }
                section = "";
                continue;
            }
        }
        match line {
            "NODE_COORD_SECTION" | "EDGE_WEIGHT_SECTION" => {
                section = if line.starts_with("NODE") { "coords" } else { "weights" };
                continue;
            }
            "DISPLAY_DATA_SECTION" | "TOUR_SECTION" | "FIXED_EDGES_SECTION" => {
                section = "skip";
                continue;
            }
            _ => {}
        }
        if section == "coords" || section == "weights" {
            for tok in line.split_whitespace() {
                numbers.push(tok.parse().map_err(|_| TsplibError::Data(format!("bad number `{tok}`")))?);
            }
        }
    }
    if dim < 2 {
        return Err(TsplibError::Header("DIMENSION".into()));
    }
    let asymmetric = match kind.as_str() {
        "TSP" => false,
        "ATSP" => true,
        other => return Err(TsplibError::Unsupported(format!("TYPE `{other}`"))),
    };
    let costs = match weight_type.as_str() {
        "EUC_2D" => {
            if numbers.len() < dim * 3 {
                return Err(TsplibError::Data(format!("{dim} coordinates expected, found {}", numbers.len() / 3)));
            }
            let pts: Vec<(f64, f64)> = numbers.chunks(3).take(dim).map(|c| (c[1], c[2])).collect();
            CostMatrix::from_fn(dim, |i, j| {
                ((pts[i].0 - pts[j].0).powi(2) + (pts[i].1 - pts[j].1).powi(2)).sqrt().round()
            })
        }
        "EXPLICIT" => explicit(dim, &weight_format, &numbers)?,
        other => return Err(TsplibError::Unsupported(format!("EDGE_WEIGHT_TYPE `{other}`"))),
    };
    Ok(TsplibInstance { name, asymmetric, costs })
}

fn explicit(n: usize, format: &str, v: &[f64]) -> Result<CostMatrix, TsplibError> {
    let need = match format {
        "FULL_MATRIX" => n * n,
        "UPPER_ROW" | "LOWER_ROW" => n * (n - 1) / 2,
        "UPPER_DIAG_ROW" | "LOWER_DIAG_ROW" => n * (n + 1) / 2,
        other => return Err(TsplibError::Unsupported(format!("EDGE_WEIGHT_FORMAT `{other}`"))),
    };
    if v.len() < need {
        return Err(TsplibError::Data(format!("{need} weights expected, found {}", v.len())));
    }
    let mut m = vec![0.0; n * n];
    let mut k = 0;
    let set = |i: usize, j: usize, w: f64, m: &mut [f64]| {
        m[i * n + j] = w;
        m[j * n + i] = w;
    };
    match format {
        "FULL_MATRIX" => m.copy_from_slice(&v[..n * n]),
        "UPPER_ROW" => {
            for i in 0..n {
                for j in i + 1..n {
                    set(i, j, v[k], &mut m);
                    k += 1;
                }
            }
        }
        "LOWER_ROW" => {
            for i in 0..n {
                for j in 0..i {
                    set(i, j, v[k], &mut m);
                    k += 1;
                }
            }
        }
        "UPPER_DIAG_ROW" => {
            for i in 0..n {
                for j in i..n {
                    set(i, j, v[k], &mut m);
                    k += 1;
                }
            }
        }
        _ => {
            for i in 0..n {
                for j in 0..=i {
                    set(i, j, v[k], &mut m);
                    k += 1;
                }
            }
        }
    }
    Ok(CostMatrix::from_fn(n, |i, j| m[i * n + j]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tsp::{solve_tour, SolverOptions};

    #[test]
    fn euc_2d_square_and_formats() {
        let t = "NAME: sq\nTYPE: TSP\nDIMENSION: 4\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n1 0 0\n2 0 10\n3 10 10\n4 10 0\nEOF\n";
        let inst = parse_tsplib(t).unwrap();
        assert_eq!(inst.costs.get(0, 2), 14.0, "TSPLIB rounds 14.14 to 14");
        assert_eq!(solve_tour(&inst.costs, &SolverOptions::default()).cost, 40.0);
        let t = "TYPE: ATSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EXPLICIT\nEDGE_WEIGHT_FORMAT: FULL_MATRIX\nEDGE_WEIGHT_SECTION\n0 1 9\n9 0 1\n1 9 0\n";
        let inst = parse_tsplib(t).unwrap();
        assert!(inst.asymmetric);
        assert_eq!(solve_tour(&inst.costs, &SolverOptions::default()).cost, 3.0);
        let t = "TYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EXPLICIT\nEDGE_WEIGHT_FORMAT: LOWER_DIAG_ROW\nEDGE_WEIGHT_SECTION\n0 2 0 3 4 0\n";
        let inst = parse_tsplib(t).unwrap();
        assert_eq!((inst.costs.get(0, 1), inst.costs.get(2, 0), inst.costs.get(1, 2)), (2.0, 3.0, 4.0));
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(parse_tsplib("TYPE: TSP\n"), Err(TsplibError::Header(_))));
        assert!(matches!(parse_tsplib("TYPE: HCP\nDIMENSION: 3\n"), Err(TsplibError::Unsupported(_))));
        let short = "TYPE: TSP\nDIMENSION: 3\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n1 0 0\n";
        assert!(matches!(parse_tsplib(short), Err(TsplibError::Data(_))));
        let bad = "TYPE: TSP\nDIMENSION: 2\nEDGE_WEIGHT_TYPE: EUC_2D\nNODE_COORD_SECTION\n1 0 x\n2 1 1\n";
        assert!(matches!(parse_tsplib(bad), Err(TsplibError::Data(_))));
    }
}
