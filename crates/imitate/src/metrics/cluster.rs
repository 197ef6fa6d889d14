//! The paper's disentanglement metrics from a `K × K` count matrix
//! `M[j][y]` = how many steps generated with latent code `j` the behaviour
//! classifier assigned to mode `y`.

/// Entropy (nats) of a non-negative vector after normalisation; `None` if it sums to zero.
fn entropy(xs: &[f64]) -> Option<f64> {
    let s: f64 = xs.iter().sum();
    if s <= 0.0 {
        return None;
    }
    Some(
        -xs.iter()
            .filter(|&&x| x > 0.0)
            .map(|&x| (x / s) * (x / s).ln())
            .sum::<f64>(),
    )
}

/// ENT: the mean of (a) the average entropy of the rows (is each code one
/// mode?) and (b) the average entropy of the non-empty columns (is each mode
/// one code?). Empty columns — modes never produced — have no entropy and are
/// left out of (b); mode collapse still shows up there as one high-entropy column.
pub fn ent(counts: &[Vec<f64>]) -> f64 {
    let k = counts.len();
    let rows: Vec<f64> = counts.iter().filter_map(|r| entropy(r)).collect();
    let cols: Vec<f64> = (0..counts.first().map_or(0, |r| r.len()))
        .filter_map(|y| entropy(&(0..k).map(|j| counts[j][y]).collect::<Vec<_>>()))
        .collect();
    let mean = |v: &[f64]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().sum::<f64>() / v.len() as f64
        }
    };
    // `+ 0.0` turns the -0.0 of all-zero entropies into 0.
    0.5 * (mean(&rows) + mean(&cols)) + 0.0
}

/// ENT as the paper reports it (the authors' evaluation): `1e-10` is added to
/// every cell, then the entropies of all K rows and all K columns are
/// averaged, so a mode no code produced counts as a uniform column (entropy
/// `ln K`), which a collapsed policy pays for.
pub fn ent_paper(counts: &[Vec<f64>]) -> f64 {
    let k = counts.len();
    let ncol = counts.first().map_or(0, |r| r.len());
    let smooth = |v: Vec<f64>| -> f64 {
        entropy(&v.into_iter().map(|x| x + 1e-10).collect::<Vec<_>>()).unwrap_or(0.0)
    };
    let rows = counts.iter().map(|r| smooth(r.clone()));
    let cols = (0..ncol).map(|y| smooth((0..k).map(|j| counts[j][y]).collect()));
    let all: Vec<f64> = rows.chain(cols).collect();
    if all.is_empty() {
        0.0
    } else {
        all.iter().sum::<f64>() / all.len() as f64 + 0.0
    }
}

/// NMI between codes and classified modes, normalised by the arithmetic mean of
/// the two entropies (scikit-learn's default). Two single-cluster labelings
/// count as identical (1.0), as in scikit-learn.
pub fn nmi(counts: &[Vec<f64>]) -> f64 {
    let total: f64 = counts.iter().flatten().sum();
    if total <= 0.0 {
        return 0.0;
    }
    let rows: Vec<f64> = counts.iter().map(|r| r.iter().sum()).collect();
    let ncol = counts.first().map_or(0, |r| r.len());
    let cols: Vec<f64> = (0..ncol)
        .map(|y| counts.iter().map(|r| r[y]).sum())
        .collect();
    let h = |v: &[f64]| entropy(v).unwrap_or(0.0);
    let (hu, hv) = (h(&rows), h(&cols));
    let mut mi = 0.0;
    for (j, r) in counts.iter().enumerate() {
        for (y, &n) in r.iter().enumerate() {
            if n > 0.0 {
                mi += (n / total) * ((n * total) / (rows[j] * cols[y])).ln();
            }
        }
    }
    let denom = 0.5 * (hu + hv);
    if denom <= 0.0 {
        1.0
    } else {
        (mi / denom).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_ent_charges_modes_never_produced() {
        // K = 6, codes covering 3 modes perfectly (pairs of codes share a mode).
        let mut m = vec![vec![0.0; 6]; 6];
        for (j, row) in m.iter_mut().enumerate() {
            row[j / 2] = 1000.0;
        }
        let (lnk, ln2) = ((6.0f64).ln(), (2.0f64).ln());
        // rows: 0 each; produced columns: ln 2 each (3 of them); empty ones: ln 6 (3 of them)
        let want = (3.0 * ln2 + 3.0 * lnk) / 12.0;
        assert!(
            (ent_paper(&m) - want).abs() < 1e-6,
            "{} vs {want}",
            ent_paper(&m)
        );
        // the pooled ENT leaves the empty columns out
        assert!((ent(&m) - 0.5 * ln2).abs() < 1e-9);
        // a perfect diagonal scores (almost) 0 either way
        let d: Vec<Vec<f64>> = (0..4)
            .map(|j| (0..4).map(|y| if j == y { 50.0 } else { 0.0 }).collect())
            .collect();
        assert!(ent_paper(&d) < 1e-8);
    }

    #[test]
    fn perfect_disentanglement() {
        let m = vec![
            vec![5.0, 0.0, 0.0],
            vec![0.0, 0.0, 7.0],
            vec![0.0, 3.0, 0.0],
        ];
        assert!((nmi(&m) - 1.0).abs() < 1e-12);
        assert!(ent(&m).abs() < 1e-12);
    }

    #[test]
    fn independent_codes_and_modes() {
        let m = vec![vec![2.0, 2.0], vec![2.0, 2.0]];
        assert!(nmi(&m).abs() < 1e-12);
        assert!((ent(&m) - std::f64::consts::LN_2).abs() < 1e-12);
    }

    #[test]
    fn mode_collapse() {
        // Every code produces mode 0: rows are pure, the single column is uniform.
        let m = vec![vec![4.0, 0.0], vec![4.0, 0.0]];
        assert_eq!(nmi(&m), 0.0);
        assert!((ent(&m) - 0.5 * std::f64::consts::LN_2).abs() < 1e-12);
    }

    #[test]
    fn hand_computed_mixed_case() {
        // labels u = [0,0,1,1], predictions v = [0,1,1,1]:
        // sklearn.metrics.normalized_mutual_info_score -> 0.3437110184854507
        let m = vec![vec![1.0, 1.0], vec![0.0, 2.0]];
        assert!((nmi(&m) - 0.343_711_018_485_450_7).abs() < 1e-12);
        // rows: H(.5,.5)=ln2, H(0,1)=0; cols: H(1,0)=0, H(1/3,2/3)=0.636514
        let want = 0.5 * (0.5 * std::f64::consts::LN_2 + 0.5 * 0.636_514_168_294_813_4);
        assert!((ent(&m) - want).abs() < 1e-12);
    }
}
