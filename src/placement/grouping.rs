//! The k-nearest-neighbour grouping of the stability classifier (`regrasp-small-v2`), computed in
//! Rust and fed to the graph as its `neighbours1` and `neighbours2` inputs.
//!
//! **Owns:** the exact kNN rule shared with `tools/train` (f32 squared distance
//! `((dx*dx + dy*dy) + dz*dz)`, the [`K`] smallest ordered by (distance, index)), and which rows are
//! the SA1 and SA2 centroids of a classifier candidate. **Must not touch:** the graphs themselves
//! (that is [`super::models`]), point preprocessing, randomness.
//!
//! **Main types:** [`nearest_k`], [`classifier_neighbours`], [`Neighbours`].
//!
//! A classifier candidate has [`CLASSIFIER_ROWS`] rows `[x, y, z, mask]`: the posed object (rows
//! 0..1024), then the support (rows 1024..2048). The SA1 centroids are rows 0..64 then 1024..1088,
//! in that order; `neighbours1[i]` holds the rows (0..2048) of the [`K`] rows nearest to SA1
//! centroid `i`. The SA2 centroids are SA1 list entries 0..16 then 64..80; `neighbours2[j]` holds
//! entries of the SA1 list (0..128), nearest to SA2 centroid `j`. Each centroid is among its own
//! neighbours (distance 0).
//!
//! Cost: one candidate is 128 × 2048 distances (vectorised, into a small buffer) and a bounded
//! insertion keeping the [`K`] best; no sort of a full row. Parallelism over candidates is the
//! caller's (the classifier's mini-batch threads).

use super::models::CLASSIFIER_ROWS;
use super::preprocess::POINTS_PER_CLOUD;

/// Neighbours per centroid, at both levels.
pub const K: usize = 16;

/// SA1 centroids per candidate: [`SA1_PER_PART`] object rows then as many support rows.
pub const SA1_CENTROIDS: usize = 2 * SA1_PER_PART;

/// SA1 centroids taken from the prefix of each part (object, support).
pub const SA1_PER_PART: usize = 64;

/// SA2 centroids per candidate: [`SA2_PER_PART`] entries of each half of the SA1 list.
pub const SA2_CENTROIDS: usize = 2 * SA2_PER_PART;

/// SA2 centroids taken from the prefix of each half of the SA1 list.
pub const SA2_PER_PART: usize = 16;

/// One candidate's row of [`CLASSIFIER_ROWS`] classifier rows `[x, y, z, mask]`.
pub type Candidate = [[f32; 4]; CLASSIFIER_ROWS];

/// Neighbour indices of one centroid, ascending by (distance, index), as the graph's int64 type.
pub type Neighbours = [i64; K];

/// The row of the candidate that is SA1 centroid `i` (0..[`SA1_CENTROIDS`]): rows 0..64, then
/// 1024..1088.
pub const fn sa1_centroid_row(i: usize) -> usize {
    if i < SA1_PER_PART {
        i
    } else {
        POINTS_PER_CLOUD + i - SA1_PER_PART
    }
}

/// The SA1 list entry that is SA2 centroid `j` (0..[`SA2_CENTROIDS`]): entries 0..16, then 64..80.
pub const fn sa2_centroid_entry(j: usize) -> usize {
    if j < SA2_PER_PART {
        j
    } else {
        SA1_PER_PART + j - SA2_PER_PART
    }
}

/// The contract's squared distance, f32, in this exact order of operations.
#[inline(always)]
fn square_distance(px: f32, py: f32, pz: f32, c: [f32; 3]) -> f32 {
    let (dx, dy, dz) = (px - c[0], py - c[1], pz - c[2]);
    (dx * dx + dy * dy) + dz * dz
}

/// Keeps the [`K`] smallest entries offered so far, ascending. An entry packs the key of a
/// distance (high 32 bits) with its index (low 32 bits), so that one integer comparison orders by
/// (distance, index).
struct Best {
    entries: [u64; K],
}

impl Best {
    fn new() -> Best {
        Best { entries: [u64::MAX; K] }
    }

    /// The entry a new one must be strictly below to enter.
    #[inline(always)]
    fn bound(&self) -> u64 {
        self.entries[K - 1]
    }

    /// The largest distance key that may still enter (with a low enough index).
    #[inline(always)]
    fn bound_key(&self) -> u32 {
        (self.bound() >> 32) as u32
    }

    /// Offers `entry`; an entry already kept (the same row offered twice) is ignored.
    #[inline(always)]
    fn offer(&mut self, entry: u64) {
        if entry >= self.bound() || self.entries.contains(&entry) {
            return;
        }
        let mut at = K - 1;
        while at > 0 && self.entries[at - 1] > entry {
            self.entries[at] = self.entries[at - 1];
            at -= 1;
        }
        self.entries[at] = entry;
    }

    fn write(&self, out: &mut Neighbours) {
        for (o, &e) in out.iter_mut().zip(&self.entries) {
            *o = i64::from(e as u32);
        }
    }
}

/// Key of a distance: its bits with the sign cleared, whose integer order is the numeric order of
/// non-negative floats (`-0.0` orders as `0.0`, every NaN after infinity, as torch sorts).
#[inline(always)]
fn key(d: f32) -> u32 {
    d.to_bits() & 0x7fff_ffff
}

#[inline(always)]
fn pack(d: f32, index: usize) -> u64 {
    (u64::from(key(d)) << 32) | index as u64
}

/// Offers every entry of `distances` to `best` (index = position); blocks with no distance below
/// the current bound are skipped by one branch-free (vectorised) test.
fn select_into(best: &mut Best, distances: &[f32]) {
    const BLOCK: usize = 16;
    let mut blocks = distances.chunks_exact(BLOCK);
    let mut base = 0;
    for block in &mut blocks {
        let bound = best.bound_key();
        if block.iter().fold(false, |a, &d| a | (key(d) <= bound)) {
            for (o, &d) in block.iter().enumerate() {
                best.offer(pack(d, base + o));
            }
        }
        base += BLOCK;
    }
    for (o, &d) in blocks.remainder().iter().enumerate() {
        best.offer(pack(d, base + o));
    }
}

/// Selects the [`K`] smallest of `distances` by (distance, index) into `out`; `distances` must
/// have at least [`K`] entries.
fn select(distances: &[f32], out: &mut Neighbours) {
    let mut best = Best::new();
    select_into(&mut best, distances);
    best.write(out);
}

/// Point coordinates as three columns, for vectorised distance loops.
struct Columns<const N: usize> {
    x: [f32; N],
    y: [f32; N],
    z: [f32; N],
}

impl<const N: usize> Columns<N> {
    fn zeroed() -> Box<Columns<N>> {
        Box::new(Columns {
            x: [0.0; N],
            y: [0.0; N],
            z: [0.0; N],
        })
    }

    /// The [`K`] nearest of the `N` points to `centroid`, using `buffer` for the distances. The
    /// rows of `hint` (e.g. the previous candidate's answer) are offered first: a good guess makes
    /// the bound tight from the start, so that almost every block is skipped; the answer does not
    /// depend on it.
    fn nearest(&self, centroid: [f32; 3], hint: Option<&Neighbours>, buffer: &mut [f32; N], out: &mut Neighbours) {
        let mut best = Best::new();
        if let Some(hint) = hint {
            for &h in hint {
                let h = h as usize;
                if h < N {
                    best.offer(pack(square_distance(self.x[h], self.y[h], self.z[h], centroid), h));
                }
            }
        }
        for (((d, &x), &y), &z) in buffer.iter_mut().zip(&self.x).zip(&self.y).zip(&self.z) {
            *d = square_distance(x, y, z, centroid);
        }
        select_into(&mut best, buffer);
        best.write(out);
    }
}

/// The [`K`] points of `points` nearest to `centroid` by the contract's rule (f32
/// `((dx*dx + dy*dy) + dz*dz)`, ascending by (distance, index)), as indices into `points`; `None`
/// when `points` has fewer than [`K`] points. Reference form of the rule for any cloud;
/// [`classifier_neighbours`] is the fast form for candidates.
pub fn nearest_k(points: &[[f32; 3]], centroid: [f32; 3]) -> Option<Neighbours> {
    if points.len() < K {
        return None;
    }
    let distances: Vec<f32> = points
        .iter()
        .map(|p| square_distance(p[0], p[1], p[2], centroid))
        .collect();
    let mut out = [0; K];
    select(&distances, &mut out);
    Some(out)
}

/// Reusable scratch space for [`classifier_neighbours_with`] (about 70 KB, on the heap). It
/// remembers the last candidate's neighbours and offers them first for the next candidate (a
/// speed-up when consecutive candidates are alike, as CEM's are; the answer does not depend on it).
pub struct Scratch {
    rows: Box<Columns<CLASSIFIER_ROWS>>,
    distances: Box<[f32; CLASSIFIER_ROWS]>,
    sa1: Box<Columns<SA1_CENTROIDS>>,
    sa1_distances: [f32; SA1_CENTROIDS],
    previous: Option<Box<([Neighbours; SA1_CENTROIDS], [Neighbours; SA2_CENTROIDS])>>,
}

impl Scratch {
    /// Fresh scratch space.
    pub fn new() -> Scratch {
        Scratch {
            rows: Columns::zeroed(),
            distances: Box::new([0.0; CLASSIFIER_ROWS]),
            sa1: Columns::zeroed(),
            sa1_distances: [0.0; SA1_CENTROIDS],
            previous: None,
        }
    }
}

impl Default for Scratch {
    fn default() -> Self {
        Scratch::new()
    }
}

/// Fills `neighbours1` (rows of the candidate, per SA1 centroid) and `neighbours2` (entries of the
/// SA1 list, per SA2 centroid) for one candidate; see the module doc for which rows are centroids.
pub fn classifier_neighbours(
    candidate: &Candidate,
    neighbours1: &mut [Neighbours; SA1_CENTROIDS],
    neighbours2: &mut [Neighbours; SA2_CENTROIDS],
) {
    classifier_neighbours_with(&mut Scratch::new(), candidate, neighbours1, neighbours2);
}

/// [`classifier_neighbours`] reusing `scratch` (no allocation).
pub fn classifier_neighbours_with(
    scratch: &mut Scratch,
    candidate: &Candidate,
    neighbours1: &mut [Neighbours; SA1_CENTROIDS],
    neighbours2: &mut [Neighbours; SA2_CENTROIDS],
) {
    let rows = &mut scratch.rows;
    for (i, r) in candidate.iter().enumerate() {
        rows.x[i] = r[0];
        rows.y[i] = r[1];
        rows.z[i] = r[2];
    }
    for (i, out) in neighbours1.iter_mut().enumerate() {
        let r = candidate[sa1_centroid_row(i)];
        let c = [r[0], r[1], r[2]];
        scratch.sa1.x[i] = c[0];
        scratch.sa1.y[i] = c[1];
        scratch.sa1.z[i] = c[2];
        let hint = scratch.previous.as_ref().map(|p| &p.0[i]);
        rows.nearest(c, hint, &mut scratch.distances, out);
    }
    for (j, out) in neighbours2.iter_mut().enumerate() {
        let e = sa2_centroid_entry(j);
        let c = [scratch.sa1.x[e], scratch.sa1.y[e], scratch.sa1.z[e]];
        let hint = scratch.previous.as_ref().map(|p| &p.1[j]);
        scratch.sa1.nearest(c, hint, &mut scratch.sa1_distances, out);
    }
    match &mut scratch.previous {
        Some(p) => **p = (*neighbours1, *neighbours2),
        None => scratch.previous = Some(Box::new((*neighbours1, *neighbours2))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seed;
    use rand::Rng as _;

    /// The rule by a full stable sort of every distance.
    fn brute(points: &[[f32; 3]], c: [f32; 3]) -> Neighbours {
        let mut order: Vec<(f32, usize)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let (dx, dy, dz) = (p[0] - c[0], p[1] - c[1], p[2] - c[2]);
                ((dx * dx + dy * dy) + dz * dz, i)
            })
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut out = [0; K];
        for (o, (_, i)) in out.iter_mut().zip(order) {
            *o = i as i64;
        }
        out
    }

    #[test]
    fn ties_go_to_the_lower_index_and_duplicates_are_all_kept() {
        // 40 points on a line at integer distances; points 10 and 30 are duplicated at 20 and
        // 25, and the centroid sits at x = 5 so that 4 and 6 (and 3 and 7, ...) tie.
        let mut points: Vec<[f32; 3]> = (0..40).map(|i| [i as f32, 0.0, 0.0]).collect();
        points[20] = points[5];
        points[25] = points[5];
        let got = nearest_k(&points, [5.0, 0.0, 0.0]).unwrap();
        // Distance 0: rows 5, 20, 25 (the duplicates, by index); then 4 before 6, 3 before 7, ...
        assert_eq!(got, [5, 20, 25, 4, 6, 3, 7, 2, 8, 1, 9, 0, 10, 11, 12, 13]);
        assert_eq!(got, brute(&points, [5.0, 0.0, 0.0]));
        // All points identical: the first K indices.
        let same = vec![[0.25f32, -1.0, 3.0]; 100];
        let got = nearest_k(&same, [0.25, -1.0, 3.0]).unwrap();
        assert_eq!(got, std::array::from_fn(|i| i as i64));
        assert_eq!(nearest_k(&same[..K - 1], [0.0; 3]), None);
    }

    #[test]
    fn nan_distances_sort_last() {
        let mut points: Vec<[f32; 3]> = (0..20).map(|i| [i as f32, 0.0, 0.0]).collect();
        points[0] = [f32::NAN, 0.0, 0.0];
        let got = nearest_k(&points, [0.0; 3]).unwrap();
        assert_eq!(got, std::array::from_fn(|i| i as i64 + 1));
    }

    /// A random candidate on a coarse grid (many exact ties and duplicates).
    fn candidate(rng: &mut seed::Rng, grid: f32) -> Box<Candidate> {
        let mut c = Box::new([[0.0f32; 4]; CLASSIFIER_ROWS]);
        for (i, r) in c.iter_mut().enumerate() {
            let mut q = || (rng.random_range(-0.1f32..0.1) / grid).round() * grid;
            *r = [q(), q(), q(), if i < POINTS_PER_CLOUD { 1.0 } else { 0.0 }];
        }
        c
    }

    #[test]
    fn classifier_neighbours_match_a_full_sort() {
        let mut rng = seed::rng(3, "grouping-test", 0);
        let mut scratch = Scratch::new();
        // A fine grid (few ties), a coarse one (many ties and duplicates), and a reused scratch.
        for grid in [1e-6f32, 0.02, 1e-6, 0.05] {
            let cand = candidate(&mut rng, grid);
            let mut n1 = [[0; K]; SA1_CENTROIDS];
            let mut n2 = [[0; K]; SA2_CENTROIDS];
            classifier_neighbours_with(&mut scratch, &cand, &mut n1, &mut n2);
            let xyz: Vec<[f32; 3]> = cand.iter().map(|r| [r[0], r[1], r[2]]).collect();
            let sa1: Vec<[f32; 3]> = (0..SA1_CENTROIDS).map(|i| xyz[sa1_centroid_row(i)]).collect();
            for (i, got) in n1.iter().enumerate() {
                let c = sa1[i];
                assert_eq!(*got, brute(&xyz, c), "grid {grid}, SA1 centroid {i}");
                // The centroid itself (or an earlier duplicate of it) is at distance 0.
                assert_eq!(xyz[got[0] as usize], c);
            }
            for (j, got) in n2.iter().enumerate() {
                let c = sa1[sa2_centroid_entry(j)];
                assert_eq!(*got, brute(&sa1, c), "grid {grid}, SA2 centroid {j}");
                assert!(got.iter().all(|&e| (0..SA1_CENTROIDS as i64).contains(&e)));
            }
            let mut again1 = [[0; K]; SA1_CENTROIDS];
            let mut again2 = [[0; K]; SA2_CENTROIDS];
            classifier_neighbours(&cand, &mut again1, &mut again2);
            assert_eq!((again1, again2), (n1, n2));
            // Hints from the same candidate (the scratch's last answer) change nothing either.
            classifier_neighbours_with(&mut scratch, &cand, &mut again1, &mut again2);
            assert_eq!((again1, again2), (n1, n2));
        }
    }

    #[test]
    fn centroid_lists_follow_the_contract() {
        let sa1: Vec<usize> = (0..SA1_CENTROIDS).map(sa1_centroid_row).collect();
        let expected: Vec<usize> = (0..64).chain(1024..1088).collect();
        assert_eq!(sa1, expected);
        let sa2: Vec<usize> = (0..SA2_CENTROIDS).map(sa2_centroid_entry).collect();
        let expected: Vec<usize> = (0..16).chain(64..80).collect();
        assert_eq!(sa2, expected);
    }
}
