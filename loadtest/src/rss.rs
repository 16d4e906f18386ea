//! Resident memory of a process from /proc/PID/status (Linux).

/// One reading, MiB.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rss {
    /// VmRSS: resident now.
    pub rss_mb: f64,
    /// VmHWM: the peak resident size since the process started.
    pub hwm_mb: f64,
}

/// Parses the VmRSS and VmHWM lines of a /proc/PID/status text.
pub fn parse(status: &str) -> Option<Rss> {
    let kib = |key: &str| -> Option<f64> {
        let line = status.lines().find(|l| l.starts_with(key))?;
        let n: f64 = line[key.len()..].split_whitespace().next()?.parse().ok()?;
        Some(n / 1024.0)
    };
    Some(Rss {
        rss_mb: (kib("VmRSS:")? * 10.0).round() / 10.0,
        hwm_mb: (kib("VmHWM:")? * 10.0).round() / 10.0,
    })
}

/// Reads process `pid`; None when it is gone or /proc is not there.
pub fn read(pid: u32) -> Option<Rss> {
    parse(&std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_proc_status() {
        let text = "Name:\tquaygrasp\nVmPeak:\t 2000000 kB\nVmHWM:\t  204800 kB\nVmRSS:\t  153600 kB\nThreads:\t9\n";
        assert_eq!(
            parse(text),
            Some(Rss {
                rss_mb: 150.0,
                hwm_mb: 200.0
            })
        );
        assert_eq!(parse("Name:\tx\n"), None);
    }

    #[test]
    fn reads_this_process() {
        let r = read(std::process::id()).expect("/proc/self");
        assert!(r.rss_mb > 0.0 && r.hwm_mb >= r.rss_mb);
    }
}
