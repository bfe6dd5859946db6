//! A small open-addressing set of `u64` keys (never `u64::MAX`), reset per use.

/// The set.
#[derive(Clone, Debug, Default)]
pub struct KeySet {
    slots: Vec<u64>,
}

impl KeySet {
    /// Empties the set and sizes it for `expected` keys.
    pub fn reset(&mut self, expected: usize) {
        let cap = (expected * 2).next_power_of_two().max(64);
        if self.slots.len() != cap {
            self.slots = vec![u64::MAX; cap];
        } else {
            self.slots.fill(u64::MAX);
        }
    }

    /// Inserts `v`; `true` if it was not present.
    #[inline]
    pub fn insert(&mut self, v: u64) -> bool {
        let mask = self.slots.len() - 1;
        // Fibonacci hashing: the top bits of the product mix every bit of the key.
        let shift = 64 - self.slots.len().trailing_zeros();
        let mut i = (v.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> shift) as usize;
        loop {
            match self.slots[i] {
                u64::MAX => {
                    self.slots[i] = v;
                    return true;
                }
                x if x == v => return false,
                _ => i = (i + 1) & mask,
            }
        }
    }

    /// Heap bytes held.
    pub fn memory_bytes(&self) -> usize {
        self.slots.capacity() * 8
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inserts_report_novelty() {
        let mut s = KeySet::default();
        s.reset(1000);
        for v in 0..1000u64 {
            assert!(s.insert(v << 43));
        }
        for v in 0..1000u64 {
            assert!(!s.insert(v << 43));
        }
        s.reset(10);
        assert!(s.insert(5 << 43));
    }
}
