//! The paper's numbers (Tables 2, 3 and 4 of Yan et al., ICCV 2019), for the side-by-side
//! columns of the report.

use serde::Serialize;

use crate::options::TableId;

/// The paper's values for one row, in the order of the measured columns of its table
/// ([`crate::report::columns`]); `None` where the paper has a dash. Table 4 has the parameter count
/// (millions) first.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PaperRow {
    /// The dataset the numbers are for (`NTU-RGB+D` or `MikuDance`).
    pub dataset: &'static str,
    /// The values.
    pub values: Vec<Option<f64>>,
}

fn some(values: &[f64]) -> Vec<Option<f64>> {
    values.iter().copied().map(Some).collect()
}

/// The paper's row of `table` labelled `label` (in `group` for Table 3), on NTU-RGB+D or MikuDance.
pub fn row(table: TableId, group: &str, label: &str, mikudance: bool) -> Option<PaperRow> {
    let dataset = if mikudance { "MikuDance" } else { "NTU-RGB+D" };
    let values = match table {
        TableId::Conditional => return None,
        // FID short / ensemble / time, IS short / ensemble / time.
        TableId::Table2 => match (label, mikudance) {
            ("ERD", false) => some(&[46.24, 41.60, 94.90, 5.11, 5.48, 1.18]),
            ("acLSTM", false) => some(&[69.86, 78.41, 82.00, 3.41, 3.24, 3.08]),
            ("HP-GAN", false) => some(&[46.31, 46.31, 112.2, 4.97, 4.97, 1.09]),
            ("Two-Stage", false) => vec![Some(87.91), None, None, Some(1.06), None, None],
            ("CSGN", false) => some(&[6.03, 5.86, 8.80, 15.40, 15.39, 12.71]),
            ("ERD", true) => some(&[54.37, 47.49, 352.1, 15.70, 22.32, 1.06]),
            ("acLSTM", true) => some(&[46.31, 50.96, 229.5, 15.28, 16.69, 3.09]),
            ("HP-GAN", true) => some(&[422.0, 422.0, 282.3, 3.58, 3.58, 1.36]),
            ("Two-Stage", true) => vec![Some(420.4), None, None, Some(2.42), None, None],
            ("CSGN", true) => some(&[22.60, 23.49, 34.74, 20.71, 20.32, 18.78]),
            _ => return None,
        },
        // FID ensemble / time.
        TableId::Table3 => {
            let ntu_miku: [f64; 4] = match (group, label) {
                ("Singular", "0") => [12.60, 13.35, 1016.87, 1013.23],
                ("Singular", "inf") => [74.65, 102.64, 652.48, 756.85],
                ("Single", "1") => [11.77, 12.36, 57.70, 58.55],
                ("Single", "10") => [14.64, 16.16, 31.97, 32.45],
                ("Single", "100") => [427.06, 427.65, 1552.46, 1525.24],
                ("Single", "1000") => [114.38, 215.51, 1546.10, 1526.41],
                ("Spectrum", "0 ~ 1") => [10.65, 11.43, 1017.67, 997.78],
                ("Spectrum", "0 ~ 10") => [7.16, 8.04, 30.63, 31.96],
                ("Spectrum", "0 ~ 100") => [5.86, 8.80, 23.49, 34.74],
                ("Spectrum", "0 ~ 1000") => [6.19, 18.73, 26.00, 73.89],
                _ => return None,
            };
            if mikudance { some(&ntu_miku[2..]) } else { some(&ntu_miku[..2]) }
        }
        // Parameters (M), FID ensemble / time.
        TableId::Table4 => {
            let ntu_miku: [f64; 6] = match label {
                "Temp-Conv" => [27.2, 22.25, 23.60, 27.3, 43.19, 50.30],
                "ST-GCN" => [20.1, 8.72, 11.73, 36.6, 35.83, 42.98],
                "ST-SGCN" => [26.2, 101.2, 102.1, 48.2, 1194.0, 1192.0],
                "CSGN-GC" => [9.4, 31.51, 33.71, 9.4, 31.20, 38.21],
                "CSGN" => [14.8, 5.86, 8.80, 17.3, 23.49, 34.74],
                "CSGN-Narrow" => [5.7, 5.13, 7.75, 6.3, 26.58, 36.89],
                _ => return None,
            };
            if mikudance { some(&ntu_miku[3..]) } else { some(&ntu_miku[..3]) }
        }
    };
    Some(PaperRow { dataset, values })
}
