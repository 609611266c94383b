//! What the figures draw of a run, gathered as it goes (`groups`): on each panel's point of
//! the further axes, the drawn airspeeds x beta0 values, one `Cell` each.

use super::layout::InstanceMeta;
use crate::analysis::Class;

/// Most instances drawn as scatter points; denser sweeps use the density map.
const SCATTER_LIMIT: usize = 20_000;

/// Most panels of one figure over the further axes' points (small multiples).
pub const MAX_PANELS: usize = 16;

/// Most cells the map figures keep, over all their panels: beyond it every panel draws
/// every k-th airspeed and beta0 (the least k that fits). A map of more cells than its
/// panel has pixels shows no more; the store holds every instance.
pub const MAX_MAP_CELLS: usize = 1 << 19;

/// The points of the further axes a figure draws: all of them up to `MAX_PANELS`, else
/// that many spread evenly from the first to the last.
fn panel_points_of(n: usize) -> Vec<usize> {
    if n <= MAX_PANELS {
        return (0..n).collect();
    }
    (0..MAX_PANELS).map(|k| k * (n - 1) / (MAX_PANELS - 1)).collect()
}

/// What the figures show of one instance.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub class: Class,
    pub beta_late_amplitude_rad: f64,
    pub envelope: crate::analysis::EnvelopeGrowth,
    pub lyapunov: Option<crate::analysis::LyapunovExponent>,
    /// Its kept Poincare betas, where the bifurcation diagram draws points (small sweeps).
    pub poincare_beta_rad: Vec<f64>,
}

/// The instances the figures draw, gathered as a run goes (`groups`): on each panel's
/// point, the drawn airspeeds x beta0 values (every one up to `MAX_MAP_CELLS`).
#[derive(Debug, Clone)]
pub struct Cells {
    /// The panels' points of the further axes.
    pub points: Vec<usize>,
    /// The airspeed and beta0 indices drawn.
    pub speeds: Vec<usize>,
    pub betas: Vec<usize>,
    /// Whether the bifurcation diagram draws Poincare points (else the density).
    pub scatter: bool,
    panel_of: Vec<Option<u32>>,
    column_of: Vec<Option<u32>>,
    row_of: Vec<Option<u32>>,
    cells: Vec<Option<Cell>>,
}

/// Every `stride`-th of `0..n`.
fn strided(n: usize, stride: usize) -> (Vec<usize>, Vec<Option<u32>>) {
    let kept: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
    let mut index = vec![None; n];
    for (k, &i) in kept.iter().enumerate() {
        index[i] = Some(k as u32);
    }
    (kept, index)
}

impl Cells {
    pub fn new(point_count: usize, speed_count: usize, beta_count: usize) -> Self {
        let points = panel_points_of(point_count);
        let (ns, nb) = (speed_count, beta_count);
        let budget = (MAX_MAP_CELLS / points.len().max(1)).max(1);
        let stride = (1..).find(|k| ns.div_ceil(*k) * nb.div_ceil(*k) <= budget).unwrap_or(1);
        let (speeds, column_of) = strided(ns, stride);
        let (betas, row_of) = strided(nb, stride);
        let mut panel_of = vec![None; point_count];
        for (k, &pt) in points.iter().enumerate() {
            panel_of[pt] = Some(k as u32);
        }
        let n = points.len() * speeds.len() * betas.len();
        Cells {
            scatter: point_count * ns * nb <= SCATTER_LIMIT && nb <= 12,
            points,
            speeds,
            betas,
            panel_of,
            column_of,
            row_of,
            cells: vec![None; n],
        }
    }

    fn slot(&self, point: usize, speed: usize, beta: usize) -> Option<usize> {
        let (k, c, r) = (self.panel_of[point]?, self.column_of[speed]?, self.row_of[beta]?);
        Some((k as usize * self.betas.len() + r as usize) * self.speeds.len() + c as usize)
    }

    /// Keeps instance `i`'s cell if a figure draws it.
    pub fn take(&mut self, m: InstanceMeta, s: &crate::analysis::TrajectorySummary) {
        let scatter = self.scatter;
        self.put_with(m, || Cell {
            class: s.class,
            beta_late_amplitude_rad: s.beta_late_amplitude_rad,
            envelope: s.envelope,
            lyapunov: s.lyapunov,
            poincare_beta_rad: if scatter { s.poincare.iter().map(|q| q.beta_rad).collect() } else { vec![] },
        });
    }

    /// Keeps `cell()` as instance `i`'s, if a figure draws it (else `cell` is not called).
    pub fn put_with(&mut self, m: InstanceMeta, cell: impl FnOnce() -> Cell) {
        if let Some(slot) = self.slot(m.point_index, m.speed_index, m.beta_index) {
            self.cells[slot] = Some(cell());
        }
    }

    /// The cell of (point, airspeed index, beta0 index), where it is drawn and ran.
    pub fn get(&self, point: usize, speed: usize, beta: usize) -> Option<&Cell> {
        self.cells[self.slot(point, speed, beta)?].as_ref()
    }

    /// Every kept cell.
    pub fn all(&self) -> impl Iterator<Item = &Cell> {
        self.cells.iter().flatten()
    }
}
