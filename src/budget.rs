//! The memory a run may use, and the check of a run's estimated need against it. The check
//! happens before any work. A size that cannot fit is refused in one line, with the
//! estimate and the limit, instead of aborting later with "memory allocation failed".
//!
//! The budget: `WINGSWEEP_MEMORY_BUDGET_GB` if set, else `DEFAULT_FRACTION` of the memory
//! this process can have. That is the smaller of the physical memory and the cgroup's
//! limit, since a Slurm job or a container usually gets less than the whole node.

use crate::error::{Error, Result};

/// The share of the available memory a run may plan to use by default.
pub const DEFAULT_FRACTION: f64 = 0.8;

/// Used where the memory cannot be read (not Linux): a conservative 8 GiB.
const FALLBACK_BYTES: f64 = 8.0 * 1024.0 * 1024.0 * 1024.0;

/// How much host memory a run may plan to use, and where that figure came from.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryBudget {
    pub bytes: f64,
    pub source: String,
}

impl MemoryBudget {
    /// The budget from the environment, or the default fraction of the available memory.
    pub fn current() -> Result<Self> {
        if let Ok(v) = std::env::var("WINGSWEEP_MEMORY_BUDGET_GB") {
            let gb: f64 = v.trim().parse().ok().filter(|g: &f64| g.is_finite() && *g > 0.0).ok_or_else(|| {
                Error::invalid("WINGSWEEP_MEMORY_BUDGET_GB", format!("'{v}' is not a positive number of gigabytes"))
            })?;
            return Ok(MemoryBudget { bytes: gb * 1e9, source: "WINGSWEEP_MEMORY_BUDGET_GB".into() });
        }
        let (available, what) = match (physical_memory_bytes(), cgroup_limit_bytes()) {
            (Some(p), Some(c)) if c < p => (c, "the cgroup's memory limit"),
            (Some(p), _) => (p, "physical memory"),
            (None, Some(c)) => (c, "the cgroup's memory limit"),
            (None, None) => (FALLBACK_BYTES, "an assumed memory size"),
        };
        Ok(MemoryBudget {
            bytes: DEFAULT_FRACTION * available,
            source: format!("{:.0} % of {} of {what}", DEFAULT_FRACTION * 100.0, human_bytes(available)),
        })
    }

    /// Refuses `need_bytes` beyond the budget: `what` names the job (`"[sweep]"`), `for_what`
    /// the size ("1e8 instances"), and `advice` what to change.
    pub fn check(&self, what: &str, need_bytes: f64, for_what: &str, advice: &str) -> Result<()> {
        if need_bytes <= self.bytes {
            return Ok(());
        }
        Err(Error::TooLarge {
            what: what.into(),
            need: format!("{} of host memory for {for_what}", human_bytes(need_bytes)),
            limit: format!("budget {}, {}", human_bytes(self.bytes), self.source),
            advice: format!("{advice}, or set WINGSWEEP_MEMORY_BUDGET_GB"),
        })
    }
}

/// `MemTotal` of /proc/meminfo.
fn physical_memory_bytes() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

/// The memory limit of this process's cgroup (v2 `memory.max`, else v1's), if one is set.
fn cgroup_limit_bytes() -> Option<f64> {
    let own = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    for line in own.lines() {
        let mut parts = line.splitn(3, ':');
        let (_, controllers, path) = (parts.next()?, parts.next()?, parts.next()?);
        let file = match controllers {
            "" => format!("/sys/fs/cgroup{path}/memory.max"),
            c if c.split(',').any(|c| c == "memory") => format!("/sys/fs/cgroup/memory{path}/memory.limit_in_bytes"),
            _ => continue,
        };
        if let Some(limit) = std::fs::read_to_string(file).ok().and_then(|t| t.trim().parse::<f64>().ok()) {
            // cgroup v1 reports "no limit" as a huge number.
            if limit < 1e18 {
                return Some(limit);
            }
        }
    }
    None
}

/// Bytes to three significant digits in the largest unit that keeps a number of at least 1
/// (decimal units: GB = 1e9).
pub fn human_bytes(bytes: f64) -> String {
    let units = [("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)];
    let (name, size) = units.into_iter().find(|&(_, size)| bytes >= size).unwrap_or(("B", 1.0));
    let v = bytes / size;
    let decimals = if v >= 100.0 {
        0
    } else if v >= 10.0 {
        1
    } else {
        2
    };
    let text = format!("{v:.decimals$}");
    let text = if text.contains('.') { text.trim_end_matches('0').trim_end_matches('.').to_string() } else { text };
    format!("{text} {name}")
}

/// A count in the form a user reads quickly: 100000000 as "1e8", 20331 as it is.
pub fn human_count(n: f64) -> String {
    if n >= 1e6 {
        format!("{n:.3e}").replace(".000e", "e").replace("e+", "e")
    } else {
        format!("{n:.0}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_need_beyond_the_budget_is_one_line_with_the_estimate_and_the_limit() {
        let b = MemoryBudget { bytes: 19e9, source: "80 % of 24 GB of physical memory".into() };
        assert!(b.check("[sweep]", 18e9, "1e7 instances", "use fewer instances").is_ok());
        let e = b.check("[sweep]", 64e9, "1e8 instances", "use fewer instances").unwrap_err().to_string();
        assert_eq!(
            e,
            "[sweep] needs about 64 GB of host memory for 1e8 instances (budget 19 GB, 80 % of 24 GB of physical memory): use fewer instances, or set \
             WINGSWEEP_MEMORY_BUDGET_GB"
        );
    }

    #[test]
    fn sizes_and_counts_read_as_a_person_writes_them() {
        assert_eq!(human_bytes(64e9), "64 GB");
        assert_eq!(human_bytes(1.5e6), "1.5 MB");
        assert_eq!(human_bytes(20.221e9), "20.2 GB");
        assert_eq!(human_bytes(2.629e12), "2.63 TB");
        assert_eq!(human_bytes(12.0), "12 B");
        assert_eq!(human_count(1e8), "1e8");
        assert_eq!(human_count(20331.0), "20331");
    }

    #[test]
    fn the_default_budget_is_a_fraction_of_a_readable_memory_size() {
        if std::env::var_os("WINGSWEEP_MEMORY_BUDGET_GB").is_some() {
            return;
        }
        let b = MemoryBudget::current().unwrap();
        assert!(b.bytes > 1e8 && b.bytes.is_finite(), "{b:?}");
        if cfg!(target_os = "linux") {
            assert!(!b.source.contains("assumed"), "{b:?}");
        }
    }
}
