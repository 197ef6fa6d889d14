//! The expert rows a discriminator trains on, laid out once per run.

use super::method::{Labels, Parts, RealSide};
use crate::data::{DemoSet, Split, Transitions};
use crate::error::Result;

/// `[n, obs + act]` rows `(s, a)`, or `[n, obs + act + k]` rows `(s, a, one-hot c)`
/// when `cond = Some((codes, k))`.
pub fn pairs(
    obs: &[f32],
    act: &[f32],
    d: usize,
    a: usize,
    cond: Option<(&[usize], usize)>,
) -> Vec<f32> {
    let n = obs.len() / d;
    let mut x = Vec::with_capacity(n * (d + a));
    for i in 0..n {
        x.extend_from_slice(&obs[i * d..(i + 1) * d]);
        x.extend_from_slice(&act[i * a..(i + 1) * a]);
    }
    match cond {
        Some((codes, k)) => with_label(&x, d + a, codes, k),
        None => x,
    }
}

/// One-hot labels appended to `(s, a)` rows: `[n, w] -> [n, w + k]`.
pub fn with_label(x: &[f32], w: usize, labels: &[usize], k: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(labels.len() * (w + k));
    for (row, &c) in x.chunks_exact(w).zip(labels) {
        out.extend_from_slice(row);
        out.extend((0..k).map(|j| if j == c { 1.0 } else { 0.0 }));
    }
    out
}

/// Expert data prepared for the discriminator.
pub struct ExpertData {
    /// `[n_u, w]` rows of `D`'s real side (the unlabeled split, or Triple-GAIL's labeled set).
    pub unl: Vec<f32>,
    /// Rows of `unl`.
    pub n_unl: usize,
    /// `[n_l, w]` labeled rows.
    pub lab: Vec<f32>,
    /// Their labels.
    pub lab_y: Vec<usize>,
    /// Triple-GAIL: `[n_s, obs + act]` pairs the selector labels (the
    /// unlabeled split), and the labeled pairs without their one-hot label.
    pub sel_unl: Vec<f32>,
    /// See `sel_unl`.
    pub sel_lab: Vec<f32>,
}

fn labels_of(t: &Transitions, truth: bool) -> Option<Vec<usize>> {
    let v = if truth { &t.mode } else { &t.label };
    v.iter().map(|&m| usize::try_from(m).ok()).collect()
}

impl ExpertData {
    /// The rows `parts` asks for, with `k` codes: `D`'s real side, the
    /// labeled set (with [`Labels::AllRows`] every row whose ground-truth mode
    /// is known), and the one-hot labels a conditional discriminator reads.
    /// A set that lacks what the method needs is a data error naming the file.
    pub fn new(demos: &DemoSet, parts: &Parts, algo: &str, k: usize) -> Result<Self> {
        let cond_k = if parts.conditional { k } else { 0 };
        let u = demos.data.of_split(Split::Unlabeled);
        let l = if parts.labels == Labels::AllRows {
            let idx: Vec<usize> = (0..demos.data.len())
                .filter(|&i| {
                    demos.data.split[i] != Split::HeldBack as u8 && demos.data.mode[i] >= 0
                })
                .collect();
            let mut l = demos.data.select(&idx);
            l.label = l.mode.clone();
            l
        } else {
            demos.data.of_split(Split::Labeled)
        };
        let lab_y = labels_of(&l, false)
            .ok_or_else(|| demos.error("labeled rows (split 1) must carry labels ≥ 0"))?;
        if u.is_empty() {
            return Err(demos.error("no unlabeled expert rows (split 0)"));
        }
        if parts.labels != Labels::None && lab_y.is_empty() {
            return Err(demos.error(format!(
                "method `{algo}` needs labeled demonstrations (split 1, or known modes for fully \
                 labeled methods); the set has none"
            )));
        }
        if parts.real_side == RealSide::Labeled {
            let lab = pairs(
                &l.obs,
                &l.actions,
                l.obs_dim,
                l.act_dim,
                Some((&lab_y, cond_k)),
            );
            return Ok(ExpertData {
                unl: lab.clone(),
                n_unl: l.len(),
                lab,
                sel_unl: pairs(&u.obs, &u.actions, u.obs_dim, u.act_dim, None),
                sel_lab: pairs(&l.obs, &l.actions, l.obs_dim, l.act_dim, None),
                lab_y,
            });
        }
        let unl_codes = if cond_k > 0 {
            Some(labels_of(&u, true).ok_or_else(|| {
                demos.error(
                    "a conditional discriminator needs the mode of every unlabeled row (`mode` key)",
                )
            })?)
        } else {
            None
        };
        let (uc, lc) = (
            unl_codes.as_deref().map(|c| (c, cond_k)),
            Some((lab_y.as_slice(), cond_k)).filter(|_| cond_k > 0),
        );
        Ok(ExpertData {
            unl: pairs(&u.obs, &u.actions, u.obs_dim, u.act_dim, uc),
            n_unl: u.len(),
            lab: pairs(&l.obs, &l.actions, l.obs_dim, l.act_dim, lc),
            lab_y,
            sel_unl: Vec::new(),
            sel_lab: Vec::new(),
        })
    }

    /// Label frequencies of the expert data (for the empirical skill prior).
    pub fn label_freqs(&self, k: usize) -> Vec<f32> {
        let mut c = vec![0.0f32; k];
        self.lab_y.iter().for_each(|&y| c[y] += 1.0);
        let total: f32 = c.iter().sum::<f32>().max(1.0);
        c.iter().map(|x| x / total).collect()
    }
}
