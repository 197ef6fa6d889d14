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
