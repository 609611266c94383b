//! The class rules, written once. They read the envelope growth rate sigma of the record
//! window and of each of its halves (`envelope`), so a class says what the envelope does,
//! not how long the window was:
//!
//! 1. `divergent`: a state went non-finite or |beta| passed the divergence bound.
//! 2. `decay`: the late half's amplitude is below the amplitude floor (the motion died
//!    out); or the envelope falls at a steady exponential rate: sigma is below
//!    -`stationary_per_s` by more than `significance_stderrs` standard errors, and the late
//!    half still falls at least `decay_straightness` times as fast as the early half (a
//!    straight log-envelope, not one levelling off towards a cycle). That is the window's
//!    verdict only: `rest::confirm` then keeps `decay` for a motion at the floor or certain
//!    to come to rest from its final state, and makes any other fall `unsettled` (it may be
//!    landing on a cycle below it).
//! 3. `lco`: a stationary envelope: |sigma| and the late half's |sigma| both at most
//!    `stationary_per_s`.
//! 4. `growing`: sigma above `stationary_per_s` by more than `significance_stderrs`
//!    standard errors, still bounded.
//! 5. `unsettled`: anything else: an envelope still levelling off, a rate inside its own
//!    uncertainty, or too few turning points for a fit.
//!
//! The periodicity of an LCO comes from its Poincare set (the ring of the latest turning
//! points): `period-n` when its maxima (or minima, whichever are more) take n <= 8
//! distinct values, within `periodicity_tolerance` of the amplitude; beyond that the set
//! alone cannot tell a torus from a strange attractor, and the largest Lyapunov exponent
//! lambda decides, where it was measured (`lyapunov = true`): `chaotic` when lambda is
//! above `stationary_per_s` by more than `significance_stderrs` standard errors (nearby
//! motions part), `quasi-periodic` when |lambda| is within that margin of 0, and
//! `aperiodic` otherwise (and without lambda).

use serde::Serialize;

use super::class::{Class, ClassifyThresholds};
use super::{EnvelopeGrowth, LyapunovExponent};

/// Most distinct Poincare maxima an LCO's period is named for (`period-n`).
pub const MAX_PERIOD: usize = 8;

/// The class from what the reduction measured (see the module's rules).
pub fn class_of(diverged: bool, amp_late_rad: f64, g: &EnvelopeGrowth, th: &ClassifyThresholds) -> Class {
    if diverged {
        return Class::Divergent;
    }
    if th.below_floor(amp_late_rad) {
        return Class::Decay;
    }
    let (Some(sigma), Some(se)) = (g.per_s, g.stderr_per_s) else {
        return Class::Unsettled;
    };
    let margin = th.stationary_per_s + th.significance_stderrs * se;
    let late = g.late_per_s.unwrap_or(f64::NAN);
    let early = g.early_per_s.unwrap_or(f64::NAN);
    if sigma < -margin && late <= th.decay_straightness * early {
        Class::Decay
    } else if sigma.abs() <= th.stationary_per_s && late.abs() <= th.stationary_per_s {
        Class::Lco
    } else if sigma > margin {
        Class::Growing
    } else {
        Class::Unsettled
    }
}

/// What an LCO's Poincare set repeats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Periodicity {
    /// n distinct maxima (1..=MAX_PERIOD): period-n.
    Period(usize),
    /// More distinct values than `MAX_PERIOD`, and lambda unmeasured or undecided.
    Aperiodic,
    /// Aperiodic with lambda 0 (within its margin): motion on a torus.
    QuasiPeriodic,
    /// Aperiodic with lambda significantly positive.
    Chaotic,
}

impl Periodicity {
    /// From the distinct maxima and minima of the Poincare set, when it has enough points
    /// to show a repeat (`None` otherwise).
    pub fn from_distinct(maxima: usize, minima: usize, points: usize) -> Option<Self> {
        let n = maxima.max(minima);
        if n == 0 {
            return None;
        }
        if n > MAX_PERIOD {
            return Some(Periodicity::Aperiodic);
        }
        // A period is seen only when the set holds it at least twice over.
        (points >= 4 * n).then_some(Periodicity::Period(n))
    }

    /// An aperiodic set told apart by the Lyapunov exponent (see the module's rules).
    pub fn with_lyapunov(self, lambda: Option<&LyapunovExponent>, th: &ClassifyThresholds) -> Self {
        let Some((l, se)) = lambda.and_then(|l| l.per_s.zip(l.stderr_per_s)) else {
            return self;
        };
        let margin = th.stationary_per_s + th.significance_stderrs * se;
        match self {
            Periodicity::Aperiodic if l > margin => Periodicity::Chaotic,
            Periodicity::Aperiodic if l.abs() <= margin => Periodicity::QuasiPeriodic,
            other => other,
        }
    }

    pub fn name(&self) -> String {
        match self {
            Periodicity::Period(n) => format!("period-{n}"),
            Periodicity::Aperiodic => "aperiodic".into(),
            Periodicity::QuasiPeriodic => "quasi-periodic".into(),
            Periodicity::Chaotic => "chaotic".into(),
        }
    }
}

impl Serialize for Periodicity {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn growth(per_s: f64, stderr: f64, early: f64, late: f64) -> EnvelopeGrowth {
        EnvelopeGrowth {
            per_s: Some(per_s),
            stderr_per_s: Some(stderr),
            early_per_s: Some(early),
            late_per_s: Some(late),
        }
    }

    #[test]
    fn each_rule_decides_its_class_and_the_rest_is_unsettled() {
        let th = ClassifyThresholds::default();
        let class = |g: &EnvelopeGrowth| class_of(false, 1e-3, g, &th);
        assert_eq!(class_of(true, 1e-3, &growth(0.0, 0.0, 0.0, 0.0), &th), Class::Divergent);
        assert_eq!(class_of(false, 1e-12, &growth(0.0, 0.0, 0.0, 0.0), &th), Class::Decay);
        assert_eq!(class_of(false, f64::NAN, &growth(0.0, 0.0, 0.0, 0.0), &th), Class::Decay);
        // A straight exponential decay; one levelling off (late half falls at 0.6x).
        assert_eq!(class(&growth(-0.5, 1e-3, -0.5, -0.49)), Class::Decay);
        assert_eq!(class(&growth(-0.074, 4e-4, -0.090, -0.058)), Class::Unsettled);
        // Stationary, and stationary overall but the late half still moving.
        assert_eq!(class(&growth(1e-4, 1e-3, 2e-4, 1e-4)), Class::Lco);
        assert_eq!(class(&growth(-0.004, 1e-4, 0.0, -0.02)), Class::Unsettled);
        // Growing (the bilinear wing at 1902 m/s over 8 s), and growth inside its error.
        assert_eq!(class(&growth(0.0898, 1.3e-4, 0.095, 0.085)), Class::Growing);
        assert_eq!(class(&growth(0.02, 0.01, 0.02, 0.02)), Class::Unsettled);
        // No fit.
        let none = EnvelopeGrowth { per_s: None, stderr_per_s: None, early_per_s: None, late_per_s: None };
        assert_eq!(class(&none), Class::Unsettled);
    }

    #[test]
    fn periodicity_names_repeats_up_to_eight_and_needs_two_repeats_to_say() {
        assert_eq!(Periodicity::from_distinct(1, 1, 16), Some(Periodicity::Period(1)));
        assert_eq!(Periodicity::from_distinct(3, 2, 16), Some(Periodicity::Period(3)));
        assert_eq!(Periodicity::from_distinct(3, 3, 10), None);
        assert_eq!(Periodicity::from_distinct(9, 9, 64), Some(Periodicity::Aperiodic));
        assert_eq!(Periodicity::from_distinct(0, 0, 0), None);
        assert_eq!(Periodicity::Period(2).name(), "period-2");
    }

    #[test]
    fn the_lyapunov_exponent_tells_quasi_periodic_from_chaotic() {
        let th = ClassifyThresholds::default();
        let l = |per_s: f64, se: f64| LyapunovExponent { per_s: Some(per_s), stderr_per_s: Some(se) };
        let of = |p: Periodicity, e: &LyapunovExponent| p.with_lyapunov(Some(e), &th);
        assert_eq!(of(Periodicity::Aperiodic, &l(0.8, 0.01)), Periodicity::Chaotic);
        assert_eq!(of(Periodicity::Aperiodic, &l(1e-3, 1e-3)), Periodicity::QuasiPeriodic);
        // Positive, but inside its own uncertainty; negative (still contracting): undecided.
        assert_eq!(of(Periodicity::Aperiodic, &l(0.05, 0.1)), Periodicity::QuasiPeriodic);
        assert_eq!(of(Periodicity::Aperiodic, &l(-0.5, 0.01)), Periodicity::Aperiodic);
        // A period is a period whatever lambda says, and nothing changes without lambda.
        assert_eq!(of(Periodicity::Period(2), &l(0.8, 0.01)), Periodicity::Period(2));
        assert_eq!(Periodicity::Aperiodic.with_lyapunov(None, &th), Periodicity::Aperiodic);
        assert_eq!(Periodicity::Chaotic.name(), "chaotic");
    }
}
