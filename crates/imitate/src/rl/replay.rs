//! SAC's replay buffer, and its copy on disk beside a resume point.
//!
//! Why a copy on disk at all: a resume point stays small enough to commit
//! and carries no buffer, and a SAC training resumed without its buffer
//! loses ground (Humanoid: most of its return within 1-2k gradient steps,
//! 100k steps to win it back). Where the folder is still there (the same
//! machine, a later session), `sac.keep_replay` lets the resume take the
//! buffer back instead. The file is the ring itself: a header, then each
//! array at its own offset, the rows pushed since the last point written
//! into their slots before each point is.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::Path;

use crate::error::{Error, Result};
use crate::rng::Rng;

const MAGIC: &[u8; 8] = b"IMREPLAY";
const VERSION: u32 = 1;
/// Header bytes: magic, version, obs and action widths, capacity.
const HEADER: u64 = 64;
/// Numbers read or written at a time.
const CHUNK: usize = 1 << 20;

/// Where the buffer stood when a resume point was written: with the file,
/// enough to take it back.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReplayMark {
    /// Rows held.
    pub len: usize,
    /// The next slot to write.
    pub next: usize,
    /// Transitions pushed since the start.
    pub pushed: u64,
}

/// Transitions for off-policy learning (a ring of `capacity` rows).
pub struct Replay {
    obs_dim: usize,
    act_dim: usize,
    capacity: usize,
    len: usize,
    next: usize,
    /// Transitions pushed since the start (the ring holds the last `len`).
    pushed: u64,
    /// `[cap, obs]`
    obs: Vec<f32>,
    /// `[cap, act]`
    act: Vec<f32>,
    /// `[cap]`
    rew: Vec<f32>,
    /// `[cap, obs]`
    next_obs: Vec<f32>,
    /// `[cap]`: 1 where the episode ended in a terminal state (no bootstrap).
    terminal: Vec<f32>,
}

/// A sampled minibatch.
#[derive(Default)]
pub struct Batch {
    /// `[b, obs]`
    pub obs: Vec<f32>,
    /// `[b, act]`
    pub act: Vec<f32>,
    /// `[b]`
    pub rew: Vec<f32>,
    /// `[b, obs]`
    pub next_obs: Vec<f32>,
    /// `[b]`
    pub terminal: Vec<f32>,
}

impl Replay {
    /// An empty buffer.
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Self {
        Replay {
            obs_dim,
            act_dim,
            capacity,
            len: 0,
            next: 0,
            pushed: 0,
            obs: vec![0.0; capacity * obs_dim],
            act: vec![0.0; capacity * act_dim],
            rew: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminal: vec![0.0; capacity],
        }
    }
    /// Rows held.
    pub fn len(&self) -> usize {
        self.len
    }
    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    /// Adds one transition (replacing the oldest when full).
    pub fn push(&mut self, obs: &[f32], act: &[f32], rew: f32, next_obs: &[f32], terminal: bool) {
        let (d, a, i) = (self.obs_dim, self.act_dim, self.next);
        self.obs[i * d..(i + 1) * d].copy_from_slice(obs);
        self.act[i * a..(i + 1) * a].copy_from_slice(act);
        self.rew[i] = rew;
        self.next_obs[i * d..(i + 1) * d].copy_from_slice(next_obs);
        self.terminal[i] = f32::from(u8::from(terminal));
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
    }
    /// `b` rows drawn uniformly with replacement into `out`.
    pub fn sample(&self, b: usize, rng: &mut Rng, out: &mut Batch) {
        use rand::Rng as _;
        let (d, a) = (self.obs_dim, self.act_dim);
        out.obs.clear();
        out.act.clear();
        out.rew.clear();
        out.next_obs.clear();
        out.terminal.clear();
        // The rows first (the same draws in the same order), so that each
        // row's observations can be fetched from memory a few rows ahead of
        // its copy: a 1M-row Humanoid buffer is 2.9 GB, and each row's first
        // cache line is a wait on main memory otherwise.
        let rows: Vec<usize> = (0..b).map(|_| rng.gen_range(0..self.len)).collect();
        const AHEAD: usize = 8;
        for &i in rows.iter().take(AHEAD) {
            self.prefetch_row(i);
        }
        for (n, &i) in rows.iter().enumerate() {
            if let Some(&ahead) = rows.get(n + AHEAD) {
                self.prefetch_row(ahead);
            }
            out.obs.extend_from_slice(&self.obs[i * d..(i + 1) * d]);
            out.act.extend_from_slice(&self.act[i * a..(i + 1) * a]);
            out.rew.push(self.rew[i]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * d..(i + 1) * d]);
            out.terminal.push(self.terminal[i]);
        }
    }
}

impl Replay {
    /// Asks for row `i`'s observations and next observations to be brought
    /// into the cache (a hint: nothing on other CPUs).
    #[inline]
    fn prefetch_row(&self, i: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let d = self.obs_dim;
            for data in [&self.obs, &self.next_obs] {
                let row = &data[i * d..(i + 1) * d];
                // Every 16th float and the last: each 64-byte line of the row.
                for k in (0..d).step_by(16).chain(d.checked_sub(1)) {
                    // SAFETY: a prefetch of an address inside the buffer;
                    // it reads nothing and cannot fault.
                    unsafe { _mm_prefetch::<_MM_HINT_T0>(row[k..].as_ptr().cast()) };
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = i;
    }

    /// Rows held, the next slot and the pushes so far.
    pub fn mark(&self) -> ReplayMark {
        ReplayMark {
            len: self.len,
            next: self.next,
            pushed: self.pushed,
        }
    }

    /// The arrays in file order, each with its row width.
    fn arrays(&self) -> [(&[f32], usize); 5] {
        let (d, a) = (self.obs_dim, self.act_dim);
        [
            (&self.obs, d),
            (&self.act, a),
            (&self.rew, 1),
            (&self.next_obs, d),
            (&self.terminal, 1),
        ]
    }

    /// The same arrays, to be filled, in the same order.
    fn arrays_mut(&mut self) -> [(&mut [f32], usize); 5] {
        let (d, a) = (self.obs_dim, self.act_dim);
        [
            (&mut self.obs, d),
            (&mut self.act, a),
            (&mut self.rew, 1),
            (&mut self.next_obs, d),
            (&mut self.terminal, 1),
        ]
    }

    fn header(&self) -> [u8; HEADER as usize] {
        let mut h = [0u8; HEADER as usize];
        h[..8].copy_from_slice(MAGIC);
        h[8..12].copy_from_slice(&VERSION.to_le_bytes());
        h[12..16].copy_from_slice(&(self.obs_dim as u32).to_le_bytes());
        h[16..20].copy_from_slice(&(self.act_dim as u32).to_le_bytes());
        h[20..28].copy_from_slice(&(self.capacity as u64).to_le_bytes());
        h
    }

    /// Writes the rows pushed since `since` pushes into their slots of the
    /// file at `path` (made with this buffer's shape if it is not there)
    /// and syncs it, so that a resume point written afterwards can count on
    /// them.
    pub fn write_since(&self, path: &Path, since: u64) -> Result<()> {
        let io = |e| Error::io(path, e);
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .map_err(io)?;
        let size = HEADER + 4 * (self.capacity * self.row_floats()) as u64;
        if f.metadata().map_err(io)?.len() != size {
            f.set_len(size).map_err(io)?;
        }
        f.write_all(&self.header()).map_err(io)?;
        let fresh = self.pushed.saturating_sub(since).min(self.capacity as u64) as usize;
        let start = (self.next + self.capacity - fresh) % self.capacity;
        // The fresh slots: [start, start + fresh), wrapping at the end.
        let first = fresh.min(self.capacity - start);
        let ranges = [(start, start + first), (0, fresh - first)];
        let mut offset = HEADER;
        for (data, w) in self.arrays() {
            for &(lo, hi) in ranges.iter().filter(|(lo, hi)| hi > lo) {
                f.seek(SeekFrom::Start(offset + 4 * (lo * w) as u64))
                    .map_err(io)?;
                for piece in data[lo * w..hi * w].chunks(CHUNK) {
                    let bytes: Vec<u8> = piece.iter().flat_map(|x| x.to_le_bytes()).collect();
                    f.write_all(&bytes).map_err(io)?;
                }
            }
            offset += 4 * (self.capacity * w) as u64;
        }
        f.sync_data().map_err(io)
    }

    /// Takes back the buffer that `mark` describes from the file at `path`
    /// (this buffer's shape); refuses a file of another shape.
    pub fn read_back(&mut self, path: &Path, mark: ReplayMark) -> Result<()> {
        let io = |e| Error::io(path, e);
        let mut f = File::open(path).map_err(io)?;
        let mut h = [0u8; HEADER as usize];
        f.read_exact(&mut h).map_err(io)?;
        let size = HEADER + 4 * (self.capacity * self.row_floats()) as u64;
        if h[..20] == self.header()[..20] && h[20..28] != self.header()[20..28] {
            let rows = u64::from_le_bytes(h[20..28].try_into().expect("8 bytes"));
            return Err(Error::config(
                "sac.keep_replay",
                format!(
                    "{} holds a buffer of {rows} rows, this training's has {} (a budget \
                     below `sac.buffer` sets the size, and it changed): resume with \
                     sac.keep_replay=false to refill the buffer instead",
                    path.display(),
                    self.capacity
                ),
            ));
        }
        if h != self.header() || f.metadata().map_err(io)?.len() != size {
            return Err(Error::config(
                "sac.keep_replay",
                format!(
                    "{} is not this training's replay buffer ({} obs, {} actions, {} rows)",
                    path.display(),
                    self.obs_dim,
                    self.act_dim,
                    self.capacity
                ),
            ));
        }
        if mark.len > self.capacity || mark.next >= self.capacity.max(1) {
            return Err(Error::config(
                "sac.keep_replay",
                format!(
                    "the resume point's buffer mark {mark:?} does not fit {} rows",
                    self.capacity
                ),
            ));
        }
        let cap = self.capacity;
        let mut offset = HEADER;
        for (data, w) in self.arrays_mut() {
            // A ring that has not wrapped holds rows [0, len); one that has, all.
            // Read in pieces: a whole Humanoid array is 1.4 GB.
            f.seek(SeekFrom::Start(offset)).map_err(io)?;
            let mut bytes = Vec::new();
            for piece in data[..mark.len * w].chunks_mut(CHUNK) {
                bytes.resize(4 * piece.len(), 0);
                f.read_exact(&mut bytes).map_err(io)?;
                for (x, b) in piece.iter_mut().zip(bytes.chunks_exact(4)) {
                    *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
            offset += 4 * (cap * w) as u64;
        }
        self.len = mark.len;
        self.next = mark.next;
        self.pushed = mark.pushed;
        Ok(())
    }

    fn row_floats(&self) -> usize {
        2 * self.obs_dim + self.act_dim + 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::seeded;

    #[test]
    fn the_replay_ring_keeps_the_latest_rows() {
        let mut r = Replay::new(1, 1, 3);
        for i in 0..5 {
            r.push(&[i as f32], &[0.0], i as f32, &[i as f32 + 1.0], i == 4);
        }
        assert_eq!(r.len(), 3);
        let mut b = Batch::default();
        r.sample(50, &mut seeded(1), &mut b);
        assert!(
            b.rew.iter().all(|&x| (2.0..=4.0).contains(&x)),
            "{:?}",
            b.rew
        );
        assert!(b.obs.iter().zip(&b.rew).all(|(o, r)| o == r));
        assert!(b
            .terminal
            .iter()
            .zip(&b.rew)
            .all(|(t, r)| (*t == 1.0) == (*r == 4.0)));
    }

    /// Pushed past its capacity, written at two points, a buffer read back
    /// from the file holds what the buffer held at the last point.
    #[test]
    fn a_buffer_written_at_its_points_reads_back_as_it_was() {
        let t = tempfile::tempdir().unwrap();
        let path = t.path().join("replay.bin");
        let row = |i: usize| {
            let x = i as f32;
            (
                [x, -x],
                [0.5 * x],
                x + 0.25,
                [x + 1.0, -x - 1.0],
                i % 7 == 6,
            )
        };
        let mut r = Replay::new(2, 1, 10);
        let mut since = 0;
        for (n, point) in [(6usize, true), (9, true), (2, false)] {
            for _ in 0..n {
                let (o, a, rew, o2, term) = row(r.mark().pushed as usize);
                r.push(&o, &a, rew, &o2, term);
            }
            if point {
                r.write_since(&path, since).unwrap();
                since = r.mark().pushed;
            }
        }
        // The last two pushes came after the last point: take back the 15th.
        let mut at_point = Replay::new(2, 1, 10);
        for i in 0..15 {
            let (o, a, rew, o2, term) = row(i);
            at_point.push(&o, &a, rew, &o2, term);
        }
        let mut back = Replay::new(2, 1, 10);
        back.read_back(&path, at_point.mark()).unwrap();
        assert_eq!(back.mark(), at_point.mark());
        assert_eq!(back.arrays(), at_point.arrays());
        // A file of another shape is refused, naming the setting.
        let mut other = Replay::new(3, 1, 10);
        let e = other
            .read_back(&path, at_point.mark())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sac.keep_replay") && e.contains("not this training"),
            "{e}"
        );
        // One of another size (a longer budget below `sac.buffer`): refused
        // with the way out.
        let e = Replay::new(2, 1, 12)
            .read_back(&path, at_point.mark())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("holds a buffer of 10 rows, this training's has 12")
                && e.contains("sac.keep_replay=false"),
            "{e}"
        );
    }
}
