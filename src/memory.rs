//! Memory known before it is spent: a run's host bytes estimated from its sphere count and
//! compared with what the machine (or its cgroup) has available, so that no config value can
//! reach an allocation abort. The GPU's own buffer limits are checked when its engine opens.

use crate::error::{Class, ResultExt};
use anyhow::{anyhow, Result};

/// Host bytes a sphere costs at the peak of a run, rounded up from the parts: the CPU engine
/// 558 B (`triax bench`, 8000 spheres, pairs and springs included), the state 104 B plus ~6
/// contact histories of 40 B, the sample or checkpoint encoding 80 B, and the GPU engine's host
/// copies (smaller than the CPU engine's).
pub const HOST_BYTES_PER_SPHERE: u64 = 1100;

/// Fixed host cost of a run besides its spheres (the binary, wgpu, buffers of the report).
pub const HOST_BYTES_FIXED: u64 = 256 << 20;

/// The estimated peak host bytes of a run of `spheres`.
pub fn host_bytes(spheres: u64) -> u64 {
    spheres
        .saturating_mul(HOST_BYTES_PER_SPHERE)
        .saturating_add(HOST_BYTES_FIXED)
}

/// Bytes this process may still allocate: the least of the kernel's `MemAvailable` and the
/// cgroup's remaining allowance; `None` where neither can be read.
pub fn available() -> Option<u64> {
    let meminfo = std::fs::read_to_string("/proc/meminfo").ok();
    let mem = meminfo.as_deref().and_then(mem_available);
    let cgroup = cgroup_room();
    match (mem, cgroup) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

/// `MemAvailable` of a /proc/meminfo text, in bytes.
fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// cgroup v2: memory.max − memory.current ("max" means no limit).
fn cgroup_room() -> Option<u64> {
    let read = |f: &str| std::fs::read_to_string(format!("/sys/fs/cgroup/{f}")).ok();
    let max: u64 = read("memory.max")?.trim().parse().ok()?;
    let current: u64 = read("memory.current")?.trim().parse().ok()?;
    Some(max.saturating_sub(current))
}

/// Refuse (exit 2) a run of `spheres` whose estimate exceeds `available` bytes.
pub fn check(spheres: u64, available: Option<u64>) -> Result<()> {
    let need = host_bytes(spheres);
    match available {
        Some(have) if need > have => Err(anyhow!(
            "sample.particles = {spheres} needs about {} of memory ({} B a sphere + {}), but {} is available; at most about {} spheres fit",
            gib(need),
            HOST_BYTES_PER_SPHERE,
            gib(HOST_BYTES_FIXED),
            gib(have),
            have.saturating_sub(HOST_BYTES_FIXED) / HOST_BYTES_PER_SPHERE
        ))
        .class(Class::BadInput),
        _ => Ok(()),
    }
}

/// Refuse a run of `spheres` that would not fit in this machine's memory now.
pub fn check_here(spheres: u64) -> Result<()> {
    check(spheres, available())
}

fn gib(bytes: u64) -> String {
    format!("{:.2} GiB", bytes as f64 / (1u64 << 30) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_billion_spheres_are_refused_naming_the_estimate_and_the_limit() {
        let e = check(2_000_000_000, Some(24 << 30)).unwrap_err();
        assert_eq!(crate::error::class_of(&e), Class::BadInput);
        let msg = format!("{e:#}");
        assert!(msg.contains("sample.particles = 2000000000"), "{msg}");
        assert!(msg.contains("24.00 GiB is available"), "{msg}");
        // The largest count it names does fit, and one more sphere past it does not.
        let most: u64 = msg
            .split("at most about ")
            .nth(1)
            .unwrap()
            .split(' ')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert!(check(most, Some(24 << 30)).is_ok());
        assert!(check(most + 1, Some(24 << 30)).is_err());
    }

    #[test]
    fn the_papers_sample_fits_and_an_unknown_limit_refuses_nothing() {
        assert!(check(8000, Some(1 << 30)).is_ok());
        assert!(check(u64::MAX, None).is_ok());
    }

    #[test]
    fn meminfo_is_read_in_bytes() {
        let text = "MemTotal:       24683600 kB\nMemAvailable:   23445000 kB\n";
        assert_eq!(mem_available(text), Some(23_445_000 * 1024));
        assert_eq!(mem_available("MemTotal: 1 kB\n"), None);
    }
}
