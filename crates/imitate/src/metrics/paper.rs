//! The figures the Ess-InfoGAIL paper reports (Fu et al., NeurIPS 2023), so
//! that reports can set ours beside them. Typed in from the paper's tables;
//! the paper's protocol is 10 seeds × 50 episodes per cell.

/// Table 1's envs, in its column order (our registry names).
pub const TABLE1_ENVS: [&str; 5] = [
    "trajectory2d",
    "reacher6",
    "pusher6",
    "walker2d",
    "humanoid",
];

/// Table 1: per method (our registry names, the paper's row order), `(NMI, ENT)`
/// per env of [`TABLE1_ENVS`].
pub const TABLE1: [(&str, [(f64, f64); 5]); 7] = [
    (
        "gail",
        [
            (0.392, 0.529),
            (0.153, 1.055),
            (0.376, 0.723),
            (0.439, 0.406),
            (0.388, 0.597),
        ],
    ),
    (
        "infogail",
        [
            (0.742, 0.371),
            (0.301, 1.113),
            (0.604, 0.551),
            (0.657, 0.284),
            (0.550, 0.487),
        ],
    ),
    (
        "acgail",
        [
            (0.783, 0.324),
            (0.537, 0.781),
            (0.754, 0.409),
            (0.658, 0.340),
            (0.544, 0.478),
        ],
    ),
    (
        "elastic-infogail",
        [
            (0.773, 0.330),
            (0.311, 1.101),
            (0.650, 0.537),
            (0.615, 0.351),
            (0.503, 0.498),
        ],
    ),
    (
        "ess-infogail-no-gs",
        [
            (0.892, 0.157),
            (0.607, 0.661),
            (0.857, 0.194),
            (0.740, 0.262),
            (0.638, 0.360),
        ],
    ),
    (
        "ess-infogail-no-rim",
        [
            (0.893, 0.159),
            (0.575, 0.725),
            (0.875, 0.188),
            (0.715, 0.274),
            (0.642, 0.347),
        ],
    ),
    (
        "ess-infogail",
        [
            (0.910, 0.131),
            (0.662, 0.587),
            (0.906, 0.144),
            (0.755, 0.237),
            (0.696, 0.206),
        ],
    ),
];

/// Table 2 (Reacher, 0.5% labels): imbalance ratio → `(InfoGAIL NMI, ENT, Ess-InfoGAIL NMI, ENT)`.
pub const TABLE2: [(f64, [f64; 4]); 6] = [
    (20.0, [0.328, 1.035, 0.704, 0.510]),
    (40.0, [0.317, 1.050, 0.693, 0.521]),
    (60.0, [0.313, 1.061, 0.687, 0.583]),
    (80.0, [0.306, 1.073, 0.681, 0.561]),
    (100.0, [0.301, 1.113, 0.662, 0.587]),
    (200.0, [0.291, 1.121, 0.625, 0.607]),
];

/// Table 3 (Reacher, imbalance 100, 0.5% labels): modes → `(InfoGAIL NMI, ENT,
/// Ess-InfoGAIL NMI)`. (Ess-InfoGAIL's ENT column is cut off in our copy of
/// the paper, except at 6 modes, where it equals Table 1's 0.587.)
pub const TABLE3: [(usize, [f64; 3]); 6] = [
    (2, [0.329, 1.031, 0.711]),
    (4, [0.319, 1.073, 0.703]),
    (6, [0.301, 1.113, 0.662]),
    (8, [0.308, 1.087, 0.651]),
    (10, [0.303, 1.076, 0.617]),
    (12, [0.298, 1.115, 0.613]),
];

/// Table 1's `(NMI, ENT)` of `method` on `env`, if the paper has the cell.
pub fn table1(method: &str, env: &str) -> Option<(f64, f64)> {
    let e = TABLE1_ENVS.iter().position(|&x| x == env)?;
    TABLE1.iter().find(|(m, _)| *m == method).map(|(_, v)| v[e])
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_reacher_cells_of_the_three_tables_agree() {
        // The paper's own consistency: Table 1's Reacher column is at imbalance 100, 6 modes.
        let (nmi, ent) = super::table1("ess-infogail", "reacher6").unwrap();
        let t2 = super::TABLE2.iter().find(|r| r.0 == 100.0).unwrap().1;
        let t3 = super::TABLE3.iter().find(|r| r.0 == 6).unwrap().1;
        assert_eq!((nmi, ent), (t2[2], t2[3]));
        assert_eq!(nmi, t3[2]);
        assert_eq!(
            super::table1("infogail", "reacher6").unwrap(),
            (t2[0], t2[1])
        );
        assert_eq!(super::table1("gail", "mars"), None);
    }
}
