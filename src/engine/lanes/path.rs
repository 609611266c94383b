//! The vector paths of the CPU engine's kernel: which instruction set a block's march is
//! compiled for, found on this CPU at run time, and capped by `WINGSWEEP_CPU_PATH`.
//!
//! Every path runs the same arithmetic in the exact march (`Arithmetic::Exact`: the scalar
//! mirror to the bit on each of them); only its speed differs. The fused step
//! (`Arithmetic::Fused`) is written for two of them, AVX-512 and AVX2 with FMA
//! (`FusedSet`); on the others it runs exact. Capping the path lets a machine with AVX-512
//! run, test and measure the AVX2 path that a CPU without it always runs.

use crate::error::{Error, Result};

/// The environment variable that caps the vector path (`VectorPath::chosen`).
pub const CPU_PATH_VAR: &str = "WINGSWEEP_CPU_PATH";

/// An instruction set the CPU engine's kernel is compiled for, the widest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum VectorPath {
    /// AVX-512 (F, VL, BW, DQ) with AVX2 and FMA: a quantity's 16 lanes in one `zmm`.
    Avx512,
    /// AVX2 with FMA: a quantity in two `ymm`.
    Avx2,
    /// AVX without FMA (the exact march only).
    Avx,
    /// The architecture's baseline (SSE2 on x86-64).
    Baseline,
}

/// The instruction sets the fused step is written for (`fused`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FusedSet {
    /// AVX-512 (F, VL) with FMA: a quantity's 16 lanes in one register.
    Avx512,
    /// AVX2 with FMA: in two.
    Avx2,
}

impl VectorPath {
    /// Every path, the widest first.
    pub const ALL: [VectorPath; 4] = [VectorPath::Avx512, VectorPath::Avx2, VectorPath::Avx, VectorPath::Baseline];

    /// The path in words: "AVX-512", "AVX2 + FMA", "AVX" or "baseline".
    pub fn name(self) -> &'static str {
        match self {
            VectorPath::Avx512 => "AVX-512",
            VectorPath::Avx2 => "AVX2 + FMA",
            VectorPath::Avx => "AVX",
            VectorPath::Baseline => "baseline",
        }
    }

    /// The path's value of `WINGSWEEP_CPU_PATH`.
    pub fn key(self) -> &'static str {
        match self {
            VectorPath::Avx512 => "avx512",
            VectorPath::Avx2 => "avx2",
            VectorPath::Avx => "avx",
            VectorPath::Baseline => "baseline",
        }
    }

    /// Whether this CPU has the path's instructions.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let avx = is_x86_feature_detected!("avx");
            let avx2 = avx && is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma");
            match self {
                VectorPath::Avx512 => {
                    avx2 && is_x86_feature_detected!("avx512f")
                        && is_x86_feature_detected!("avx512vl")
                        && is_x86_feature_detected!("avx512bw")
                        && is_x86_feature_detected!("avx512dq")
                }
                VectorPath::Avx2 => avx2,
                VectorPath::Avx => avx,
                VectorPath::Baseline => true,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == VectorPath::Baseline
        }
    }

    /// The paths this CPU has, the widest first (the baseline always).
    pub fn available_paths() -> Vec<VectorPath> {
        VectorPath::ALL.into_iter().filter(|p| p.available()).collect()
    }

    /// The widest path this CPU has.
    pub fn detected() -> VectorPath {
        VectorPath::ALL.into_iter().find(|p| p.available()).unwrap_or(VectorPath::Baseline)
    }

    /// The path the CPU engine runs: the widest this CPU has, or `WINGSWEEP_CPU_PATH`
    /// where set (a path this CPU lacks, or a name that is none, is an error).
    pub fn chosen() -> Result<VectorPath> {
        match std::env::var(CPU_PATH_VAR) {
            Ok(v) if !v.trim().is_empty() => VectorPath::parse_available(v.trim()),
            _ => Ok(VectorPath::detected()),
        }
    }

    /// The path named `key` (`VectorPath::key`), if this CPU has it.
    pub fn parse_available(key: &str) -> Result<VectorPath> {
        let keys: Vec<&str> = VectorPath::ALL.iter().map(|p| p.key()).collect();
        let path = VectorPath::ALL
            .into_iter()
            .find(|p| p.key().eq_ignore_ascii_case(key))
            .ok_or_else(|| Error::invalid(CPU_PATH_VAR, format!("'{key}' is not one of {}", keys.join(", "))))?;
        path.require()
    }

    /// The path, if this CPU has it.
    pub fn require(self) -> Result<VectorPath> {
        if !self.available() {
            let has: Vec<&str> = VectorPath::available_paths().iter().map(|p| p.key()).collect();
            return Err(Error::invalid(
                CPU_PATH_VAR,
                format!("this CPU has no {} (it has {})", self.name(), has.join(", ")),
            ));
        }
        Ok(self)
    }

    /// The fused step's set on this path, if it has one.
    pub fn fused_set(self) -> Option<FusedSet> {
        match self {
            VectorPath::Avx512 => Some(FusedSet::Avx512),
            VectorPath::Avx2 => Some(FusedSet::Avx2),
            VectorPath::Avx | VectorPath::Baseline => None,
        }
    }
}

impl FusedSet {
    /// Every set, the widest first.
    pub const ALL: [FusedSet; 2] = [FusedSet::Avx512, FusedSet::Avx2];

    pub fn name(self) -> &'static str {
        match self {
            FusedSet::Avx512 => "AVX-512",
            FusedSet::Avx2 => "AVX2",
        }
    }

    /// The vector path the set is written for.
    pub fn path(self) -> VectorPath {
        match self {
            FusedSet::Avx512 => VectorPath::Avx512,
            FusedSet::Avx2 => VectorPath::Avx2,
        }
    }

    /// Whether this CPU has the set.
    pub fn available(self) -> bool {
        self.path().available()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paths_nest_and_the_baseline_is_always_there() {
        let paths = VectorPath::available_paths();
        assert_eq!(paths.last(), Some(&VectorPath::Baseline));
        assert_eq!(paths[0], VectorPath::detected());
        // A CPU with a path has every narrower one.
        let first = VectorPath::ALL.iter().position(|&p| p == paths[0]).unwrap();
        assert_eq!(paths, VectorPath::ALL[first..].to_vec());
        for set in FusedSet::ALL {
            assert_eq!(set.path().fused_set(), Some(set));
            assert_eq!(set.available(), paths.contains(&set.path()));
        }
    }

    #[test]
    fn a_path_is_chosen_by_name_and_refused_where_this_cpu_lacks_it() {
        for p in VectorPath::ALL {
            let got = VectorPath::parse_available(&p.key().to_uppercase());
            match got {
                Ok(q) => assert!(p == q && p.available()),
                Err(e) => {
                    assert!(!p.available());
                    let s = e.to_string();
                    assert!(s.contains(CPU_PATH_VAR) && s.contains(p.name()), "{s}");
                }
            }
        }
        let e = VectorPath::parse_available("sse9").unwrap_err().to_string();
        assert!(e.contains("'sse9' is not one of avx512, avx2, avx, baseline"), "{e}");
    }
}
