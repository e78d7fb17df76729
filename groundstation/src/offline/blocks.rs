//! The fit's time blocks: the session's time axis cut into blocks of `block_s` on a grid that
//! starts at the session start. Each block is fitted on its own — over its core widened by
//! `overlap_s` on both sides (the sequence smoother's context), keeping only the frames of its
//! core — so a block's result depends on the session and the settings alone, never on which
//! range or shard asked for it. That is what makes `--range`/`--shard` parts merge into
//! exactly the single-process result, and what lets one process fit the blocks in parallel.

use aircap_protocol::Timestamp;

use super::range::TimeRange;

/// The block grid of one session.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockGrid {
    pub session_start: Timestamp,
    pub block_s: f64,
    pub overlap_s: f64,
}

/// One block: `core` frames are its result; `window` frames are fitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    pub index: i64,
    /// `[start, end)`.
    pub core: (Timestamp, Timestamp),
    /// `[start, end)`: the core widened by the overlap.
    pub window: (Timestamp, Timestamp),
}

impl Block {
    pub fn in_core(&self, t: Timestamp) -> bool {
        t >= self.core.0 && t < self.core.1
    }
    pub fn in_window(&self, t: Timestamp) -> bool {
        t >= self.window.0 && t < self.window.1
    }
}

impl BlockGrid {
    /// `block_s` > 0 and `overlap_s` ≥ 0, both finite (the CLI checks; here a bad value would
    /// make every frame one block).
    pub fn new(session_start: Timestamp, block_s: f64, overlap_s: f64) -> Result<Self, String> {
        if !(block_s.is_finite() && block_s > 0.0) {
            return Err(format!("block length {block_s} s must be a finite number > 0"));
        }
        if !(overlap_s.is_finite() && overlap_s >= 0.0) {
            return Err(format!("block overlap {overlap_s} s must be a finite number ≥ 0"));
        }
        Ok(BlockGrid {
            session_start,
            block_s,
            overlap_s,
        })
    }

    fn block_ns(&self) -> i64 {
        ((self.block_s * 1e9).round() as i64).max(1)
    }

    /// The block whose core holds `t`.
    pub fn index_of(&self, t: Timestamp) -> i64 {
        (t.as_nanos() - self.session_start.as_nanos()).div_euclid(self.block_ns())
    }

    pub fn block(&self, index: i64) -> Block {
        let s = self.session_start.plus_nanos(index * self.block_ns());
        let e = self.session_start.plus_nanos((index + 1) * self.block_ns());
        let o = (self.overlap_s * 1e9).round() as i64;
        Block {
            index,
            core: (s, e),
            window: (s.plus_nanos(-o), e.plus_nanos(o)),
        }
    }

    /// The blocks whose cores hold at least one of `times` inside `range`, in time order.
    pub fn blocks_for(&self, times: impl IntoIterator<Item = Timestamp>, range: &TimeRange) -> Vec<Block> {
        let mut idx: Vec<i64> = times
            .into_iter()
            .filter(|t| range.contains(*t))
            .map(|t| self.index_of(t))
            .collect();
        idx.sort_unstable();
        idx.dedup();
        idx.into_iter().map(|i| self.block(i)).collect()
    }

    /// Shard `k` of `n` (1-based) of the blocks holding `times`: contiguous, as equal in count
    /// as they divide; the range covering exactly their cores. `None` when the shard is empty
    /// (more shards than blocks).
    pub fn shard_range(&self, times: impl IntoIterator<Item = Timestamp>, k: usize, n: usize) -> Option<TimeRange> {
        let blocks = self.blocks_for(times, &TimeRange::ALL);
        if n == 0 || k == 0 || k > n {
            return None;
        }
        let nb = blocks.len();
        let (a, b) = ((k - 1) * nb / n, k * nb / n);
        if a >= b {
            return None;
        }
        // Ends included in a `TimeRange`: stop 1 ns before the next core.
        Some(TimeRange {
            start: Some(blocks[a].core.0),
            end: Some(blocks[b - 1].core.1.plus_nanos(-1)),
        })
    }
}

/// `K/N` on the command line: shard K (1-based) of N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("shard {s:?}: expected K/N with 1 ≤ K ≤ N, e.g. 2/8");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (k, n): (usize, usize) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if k == 0 || k > n {
            return Err(bad());
        }
        Ok(Shard { k, n })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: i64) -> Timestamp {
        Timestamp::from_millis(v)
    }

    #[test]
    fn every_time_has_one_core_and_windows_overlap_by_the_margin() {
        let g = BlockGrid::new(ms(1000), 10.0, 2.0).unwrap();
        for t in [1000, 5000, 10_999, 11_000, 11_001, 34_567] {
            let b = g.block(g.index_of(ms(t)));
            assert!(b.in_core(ms(t)) && b.in_window(ms(t)), "{t}");
            assert!(!g.block(b.index + 1).in_core(ms(t)) && !g.block(b.index - 1).in_core(ms(t)));
        }
        let b = g.block(1);
        assert_eq!(b.core, (ms(11_000), ms(21_000)));
        assert_eq!(b.window, (ms(9_000), ms(23_000)));
        // Before the session start: block −1, not 0.
        assert_eq!(g.index_of(ms(999)), -1);
    }

    #[test]
    fn shards_tile_the_blocks_and_empty_shards_are_none() {
        let g = BlockGrid::new(ms(0), 10.0, 2.0).unwrap();
        let times: Vec<Timestamp> = (0..45).map(|s| ms(s * 1000)).collect(); // blocks 0..=4
        let shards: Vec<TimeRange> = (1..=3).map(|k| g.shard_range(times.clone(), k, 3).unwrap()).collect();
        for t in &times {
            assert_eq!(shards.iter().filter(|r| r.contains(*t)).count(), 1, "{t:?}");
        }
        assert_eq!(
            g.shard_range(times.clone(), 1, 1),
            Some(TimeRange {
                start: Some(ms(0)),
                end: Some(ms(50_000).plus_nanos(-1)),
            })
        );
        // 6 shards of 5 blocks: one is empty, the others still tile.
        let six: Vec<Option<TimeRange>> = (1..=6).map(|k| g.shard_range(times.clone(), k, 6)).collect();
        assert_eq!(six.iter().filter(|r| r.is_none()).count(), 1, "{six:?}");
        for t in &times {
            assert_eq!(six.iter().flatten().filter(|r| r.contains(*t)).count(), 1, "{t:?}");
        }
        assert_eq!(g.blocks_for(times, &shards[1]).len(), 2);
        for bad in ["0/3", "4/3", "a/b", "3", "1/0"] {
            assert!(bad.parse::<Shard>().unwrap_err().contains(bad), "{bad}");
        }
        assert_eq!("2/8".parse::<Shard>(), Ok(Shard { k: 2, n: 8 }));
        assert!(BlockGrid::new(ms(0), 0.0, 1.0).is_err() && BlockGrid::new(ms(0), 5.0, f64::NAN).is_err());
    }
}
