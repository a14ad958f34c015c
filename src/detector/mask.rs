//! A binary image: the representation every stage after thresholding works on.

/// A row-major binary image; `true` is foreground (fiber).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mask {
    pub width: usize,
    pub height: usize,
    pub data: Vec<bool>,
}

impl Mask {
    /// An all-background mask.
    pub fn new(width: usize, height: usize) -> Self {
        Mask {
            width,
            height,
            data: vec![false; width * height],
        }
    }

    /// Builds a mask from rows of `'#'` (foreground) and anything else
    /// (background); handy in tests and doc examples.
    ///
    /// ```
    /// use fiber_ends::detector::Mask;
    /// let m = Mask::from_ascii(&["#..", ".#."]);
    /// assert_eq!((m.width, m.height), (3, 2));
    /// assert!(m.get(1, 1) && !m.get(2, 1));
    /// ```
    pub fn from_ascii(rows: &[&str]) -> Self {
        let height = rows.len();
        let width = rows.first().map_or(0, |r| r.chars().count());
        let mut mask = Mask::new(width, height);
        for (y, row) in rows.iter().enumerate() {
            for (x, c) in row.chars().enumerate().take(width) {
                mask.set(x, y, c == '#');
            }
        }
        mask
    }

    #[inline]
    pub fn get(&self, x: usize, y: usize) -> bool {
        self.data[y * self.width + x]
    }

    /// Like [`Mask::get`], but background outside the image (zero padding).
    #[inline]
    pub fn get_padded(&self, x: isize, y: isize) -> bool {
        x >= 0
            && y >= 0
            && (x as usize) < self.width
            && (y as usize) < self.height
            && self.data[y as usize * self.width + x as usize]
    }

    #[inline]
    pub fn set(&mut self, x: usize, y: usize, value: bool) {
        self.data[y * self.width + x] = value;
    }

    /// Number of foreground pixels.
    pub fn count(&self) -> usize {
        self.data.iter().filter(|&&v| v).count()
    }
}
