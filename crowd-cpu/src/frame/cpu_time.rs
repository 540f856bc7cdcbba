//! The process's CPU time (all its threads), read beside the frame's wall-clock stage timings.
//!
//! On a shared machine a frame's wall time also holds the time this machine's cores spent on
//! someone else's work: on the project's 2-core VM the same frame took 7 to 14 ms of wall time
//! from one minute to the next while its CPU time moved far less (crowd-cpu/FRAME.md, "Session
//! 8"). CPU time says what the frame's work costs; wall time what a user waited.

/// CPU time of this process so far, all threads, in milliseconds (`CLOCK_PROCESS_CPUTIME_ID`);
/// NaN where the platform has no such clock, so that a difference of two reads is NaN ("not
/// measured") and never a made-up 0.
pub fn process_cpu_ms() -> f64 {
    #[cfg(unix)]
    {
        let mut t = libc::timespec {
            tv_sec: 0,
            tv_nsec: 0,
        };
        // SAFETY: `t` is a valid, writable timespec; the call writes nothing else.
        if unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) } == 0 {
            return t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 * 1e-6;
        }
        f64::NAN
    }
    #[cfg(not(unix))]
    {
        f64::NAN
    }
}

/// The CPU time of the last frame, milliseconds of all threads (NaN where not measured).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct FrameCpuTime {
    /// The frame less its rasterization and triangle culling: the CPU-time counterpart of
    /// `StageTimings::total - raster - triangles` (on two cores at least half of it is wall time).
    pub without_raster: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clock is there and counts work: spinning advances it by 20 ms well within 10 s of wall
    /// time (other tests' threads count too, so only a lower bound is asserted), and it never
    /// runs backwards.
    #[cfg(unix)]
    #[test]
    fn the_process_clock_counts_work() {
        let a = process_cpu_ms();
        assert!(a.is_finite() && a >= 0.0, "{a}");
        let (t, mut x, mut last) = (std::time::Instant::now(), 1u64, a);
        while last - a < 20.0 && t.elapsed().as_secs() < 10 {
            for _ in 0..10_000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            let now = process_cpu_ms();
            assert!(now >= last, "the clock went back from {last} to {now}");
            last = now;
        }
        assert!(
            last - a >= 20.0,
            "{} ms counted in {:?}",
            last - a,
            t.elapsed()
        );
    }
}
