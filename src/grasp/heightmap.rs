//! The world-frame height map: a regular xy grid holding the highest point
//! seen in each cell. Top-down grasps and grab bites only ever meet the top
//! of what lies below them, so a 2.5-D map is exact for their collision checks.

/// Marks a cell nothing was seen in (and `max` with any height replaces it).
pub const UNKNOWN: f32 = f32::NEG_INFINITY;

/// Heights binned on a grid aligned with the world x and y axes.
#[derive(Debug, Clone)]
pub struct HeightMap {
    /// World x of the grid's lower edge.
    pub x0: f64,
    /// World y of the grid's lower edge.
    pub y0: f64,
    /// Side of a cell, metres.
    pub cell: f64,
    /// 1 / `cell`: binning multiplies instead of dividing.
    pub inv_cell: f64,
    /// Cells along x.
    pub nx: usize,
    /// Cells along y.
    pub ny: usize,
    /// Highest world z per cell, [`UNKNOWN`] where nothing was seen. Row-major (y rows).
    pub top: Vec<f32>,
    /// Points binned per cell (saturating): evidence behind `top`.
    pub count: Vec<u16>,
    /// Of those, points the sensor measured (not filled or predicted).
    pub measured: Vec<u16>,
    /// Cells whose `top` was interpolated from neighbours, not observed.
    pub filled: Vec<bool>,
}

/// An oriented rectangle in the xy plane: points c + s·axis + t·perp with
/// s in `s_range` and t in `t_range`, perp = axis turned +90°.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Reference point in world xy.
    pub centre: [f64; 2],
    /// Unit direction of the s coordinate.
    pub axis: [f64; 2],
    /// Extent along `axis` relative to `centre`.
    pub s_range: (f64, f64),
    /// Extent across `axis` relative to `centre`.
    pub t_range: (f64, f64),
}

impl Rect {
    /// The world xy of the point `s` along the axis and `t` across it.
    pub fn at(&self, s: f64, t: f64) -> [f64; 2] {
        let [ax, ay] = self.axis;
        [
            self.centre[0] + s * ax - t * ay,
            self.centre[1] + s * ay + t * ax,
        ]
    }

    /// The four corners in world xy.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        [
            self.at(self.s_range.0, self.t_range.0),
            self.at(self.s_range.1, self.t_range.0),
            self.at(self.s_range.1, self.t_range.1),
            self.at(self.s_range.0, self.t_range.1),
        ]
    }

    /// Whether world point (x, y) lies inside.
    pub fn contains(&self, x: f64, y: f64) -> bool {
        let (dx, dy) = (x - self.centre[0], y - self.centre[1]);
        let s = dx * self.axis[0] + dy * self.axis[1];
        let t = -dx * self.axis[1] + dy * self.axis[0];
        s >= self.s_range.0 && s <= self.s_range.1 && t >= self.t_range.0 && t <= self.t_range.1
    }

    /// The same rectangle grown by `m` on every side.
    pub fn grown(&self, m: f64) -> Self {
        Self {
            s_range: (self.s_range.0 - m, self.s_range.1 + m),
            t_range: (self.t_range.0 - m, self.t_range.1 + m),
            ..*self
        }
    }

    /// Area, m².
    pub fn area(&self) -> f64 {
        (self.s_range.1 - self.s_range.0).max(0.0) * (self.t_range.1 - self.t_range.0).max(0.0)
    }
}

/// What a rectangle covers in the map.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RectStats {
    /// Cells whose centre lies inside.
    pub cells: u32,
    /// Of those, cells with no data (neither seen nor filled).
    pub unknown: u32,
    /// Of those, cells holding at least one sensor-measured point.
    pub measured: u32,
    /// Sensor-measured points binned in those cells (saturating per cell).
    pub measured_points: u32,
    /// Highest `top` among known cells ([`UNKNOWN`] if none).
    pub max_top: f32,
}

impl HeightMap {
    /// An empty map; `None` for a degenerate or oversized grid.
    pub fn new(x0: f64, y0: f64, cell: f64, nx: usize, ny: usize) -> Option<Self> {
        let n = nx.checked_mul(ny)?;
        let cell_ok = cell.is_finite() && cell > 0.0;
        if n == 0 || n > 4_000_000 || !cell_ok || !x0.is_finite() || !y0.is_finite() {
            return None;
        }
        Some(Self {
            x0,
            y0,
            cell,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            top: vec![UNKNOWN; n],
            count: vec![0; n],
            measured: vec![0; n],
            filled: vec![false; n],
        })
    }

    pub fn len(&self) -> usize {
        self.top.len()
    }

    pub fn is_empty(&self) -> bool {
        self.top.is_empty()
    }

    /// Cell index holding world (x, y), if inside the grid.
    #[inline]
    pub fn cell_of(&self, x: f64, y: f64) -> Option<usize> {
        let fx = (x - self.x0) * self.inv_cell;
        let fy = (y - self.y0) * self.inv_cell;
        if !(fx >= 0.0 && fy >= 0.0) {
            return None;
        }
        let (i, j) = (fx as usize, fy as usize);
        (i < self.nx && j < self.ny).then_some(j * self.nx + i)
    }

    /// World xy of a cell's centre.
    pub fn centre(&self, idx: usize) -> (f64, f64) {
        let (i, j) = (idx % self.nx, idx / self.nx);
        (
            self.x0 + (i as f64 + 0.5) * self.cell,
            self.y0 + (j as f64 + 0.5) * self.cell,
        )
    }

    /// Whether a cell has a height (observed or filled).
    pub fn known(&self, idx: usize) -> bool {
        self.top[idx] > UNKNOWN
    }

    /// Adds one world point.
    #[inline]
    pub fn insert(&mut self, idx: usize, z: f32, measured: bool) {
        if z > self.top[idx] {
            self.top[idx] = z;
        }
        self.count[idx] = self.count[idx].saturating_add(1);
        if measured {
            self.measured[idx] = self.measured[idx].saturating_add(1);
        }
    }

    /// Fills isolated unknown cells (at least 5 of 8 neighbours observed, all
    /// within `max_spread` of each other) with their neighbours' mean: pixel
    /// footprints that fall between cell centres leave such pinholes in smooth
    /// surfaces, which would otherwise cut segments apart. Gaps at depth
    /// edges (occlusion shadows) stay unknown: filling them would invent a
    /// ramp between the object and the floor.
    pub fn fill_pinholes(&mut self, max_spread: f32) {
        let (nx, ny) = (self.nx, self.ny);
        if nx < 3 || ny < 3 {
            return;
        }
        let mut fills = Vec::new();
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let k = j * nx + i;
                if self.known(k) {
                    continue;
                }
                let (mut n, mut sum, mut lo, mut hi) = (0u32, 0f64, f32::MAX, f32::MIN);
                for dj in [-1isize, 0, 1] {
                    for di in [-1isize, 0, 1] {
                        let q = (k as isize + dj * nx as isize + di) as usize;
                        if q != k && self.count[q] > 0 {
                            let z = self.top[q];
                            n += 1;
                            sum += z as f64;
                            lo = lo.min(z);
                            hi = hi.max(z);
                        }
                    }
                }
                if n >= 5 && hi - lo <= max_spread {
                    fills.push((k, (sum / n as f64) as f32));
                }
            }
        }
        for (k, z) in fills {
            self.top[k] = z;
            self.filled[k] = true;
        }
    }

    /// Robust noise level of the cell heights, metres: the median absolute
    /// second difference along rows and columns, scaled to a Gaussian σ.
    /// Planes and slopes have zero second difference, so only noise, edges
    /// and creases contribute, and the median ignores the latter two.
    pub fn noise_sigma(&self) -> f64 {
        let (nx, ny) = (self.nx, self.ny);
        let mut d2: Vec<f32> = Vec::with_capacity(self.len() / 2);
        let obs = |k: usize| self.count[k] > 0;
        // Every other cell along both directions: enough samples, half the work.
        for j in (0..ny).step_by(2) {
            for i in (1..nx.saturating_sub(1)).step_by(2) {
                let k = j * nx + i;
                if obs(k - 1) && obs(k) && obs(k + 1) {
                    d2.push((self.top[k - 1] - 2.0 * self.top[k] + self.top[k + 1]).abs());
                }
            }
        }
        for j in (1..ny.saturating_sub(1)).step_by(2) {
            for i in (0..nx).step_by(2) {
                let k = j * nx + i;
                if obs(k - nx) && obs(k) && obs(k + nx) {
                    d2.push((self.top[k - nx] - 2.0 * self.top[k] + self.top[k + nx]).abs());
                }
            }
        }
        if d2.len() < 16 {
            return 0.0;
        }
        let mid = d2.len() / 2;
        let (_, m, _) = d2.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
        // For Gaussian noise σ the second difference has σ√6 and median |·| 0.6745·σ√6.
        (*m as f64 / (0.6745 * 6f64.sqrt())).max(0.0)
    }

    /// Cells whose centre lies inside `rect`, and what they hold.
    pub fn rect_stats(&self, rect: &Rect) -> RectStats {
        let mut st = RectStats {
            max_top: UNKNOWN,
            ..Default::default()
        };
        self.for_cells_in(rect, |k| {
            st.cells += 1;
            if !self.known(k) {
                st.unknown += 1;
            } else if self.top[k] > st.max_top {
                st.max_top = self.top[k];
            }
            if self.measured[k] > 0 {
                st.measured += 1;
                st.measured_points += self.measured[k] as u32;
            }
        });
        st
    }

    /// Calls `f` for every cell whose centre lies inside `rect`.
    pub fn for_cells_in(&self, rect: &Rect, mut f: impl FnMut(usize)) {
        let corners = rect.corners();
        let (mut lo_x, mut lo_y, mut hi_x, mut hi_y) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for c in &corners {
            lo_x = lo_x.min(c[0]);
            lo_y = lo_y.min(c[1]);
            hi_x = hi_x.max(c[0]);
            hi_y = hi_y.max(c[1]);
        }
        if !(lo_x.is_finite() && lo_y.is_finite() && hi_x.is_finite() && hi_y.is_finite()) {
            return;
        }
        let to_i = |v: f64, o: f64, n: usize| ((v - o) / self.cell - 0.5).clamp(-1.0, n as f64);
        let i0 = to_i(lo_x, self.x0, self.nx).ceil().max(0.0) as usize;
        let i1 = to_i(hi_x, self.x0, self.nx).floor();
        let j0 = to_i(lo_y, self.y0, self.ny).ceil().max(0.0) as usize;
        let j1 = to_i(hi_y, self.y0, self.ny).floor();
        if i1 < 0.0 || j1 < 0.0 {
            return;
        }
        let (i1, j1) = (
            (i1 as usize).min(self.nx - 1),
            (j1 as usize).min(self.ny - 1),
        );
        for j in j0..=j1 {
            let y = self.y0 + (j as f64 + 0.5) * self.cell;
            for i in i0..=i1 {
                let x = self.x0 + (i as f64 + 0.5) * self.cell;
                if rect.contains(x, y) {
                    f(j * self.nx + i);
                }
            }
        }
    }
}
