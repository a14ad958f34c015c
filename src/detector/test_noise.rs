//! Deterministic noise for the detector's tests: the C standard's example linear congruential
//! generator, so that every test image is the same on every platform and in every run.

/// The generator's state; each draw advances it once.
pub(crate) struct Lcg(u32);

impl Lcg {
    pub(crate) fn new(seed: u32) -> Lcg {
        Lcg(seed)
    }

    /// The next state, all 32 bits (the low ones are the weakest).
    pub(crate) fn next_state(&mut self) -> u32 {
        self.0 = self.0.wrapping_mul(1_103_515_245).wrapping_add(12345);
        self.0
    }

    /// The next state's 16 high bits.
    pub(crate) fn next_bits(&mut self) -> u32 {
        self.next_state() >> 16
    }

    /// The next noise sample: an integer from `-half` to `half` levels.
    pub(crate) fn levels(&mut self, half: u32) -> i32 {
        (self.next_bits() % (2 * half + 1)) as i32 - half as i32
    }
}
