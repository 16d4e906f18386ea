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

/// CPU time, in seconds, from /proc: the whole machine's busy time and single processes'.
pub mod cpu {
    /// Clock ticks per second of /proc's counters (USER_HZ, 100 on Linux).
    const TICKS: f64 = 100.0;

    /// Busy CPU-seconds of the whole machine since boot (all but idle and iowait).
    pub fn machine_busy_s() -> Option<f64> {
        let text = std::fs::read_to_string("/proc/stat").ok()?;
        machine_busy_from(&text)
    }

    /// [`machine_busy_s`] from a /proc/stat text.
    pub fn machine_busy_from(stat: &str) -> Option<f64> {
        let line = stat.lines().find(|l| l.starts_with("cpu "))?;
        let v: Vec<f64> = line
            .split_whitespace()
            .skip(1)
            .filter_map(|t| t.parse().ok())
            .collect();
        if v.len() < 8 {
            return None;
        }
        // user nice system idle iowait irq softirq steal: busy = all but idle and iowait.
        Some((v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) / TICKS)
    }

    /// User + system CPU-seconds of process `pid` (all its threads).
    pub fn process_s(pid: u32) -> Option<f64> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        process_from(&text)
    }

    /// [`process_s`] from a /proc/PID/stat text.
    pub fn process_from(stat: &str) -> Option<f64> {
        // The command name may hold spaces and parentheses: fields start after the last ')'.
        let rest = &stat[stat.rfind(')')? + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        let utime: f64 = f.get(11)?.parse().ok()?;
        let stime: f64 = f.get(12)?.parse().ok()?;
        Some((utime + stime) / TICKS)
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn parses_proc_stat_lines() {
            let stat = "cpu  100 50 30 1000 20 5 5 10 0 0\ncpu0 50 25 15 500 10 2 3 5 0 0\n";
            assert_eq!(machine_busy_from(stat), Some(2.0));
            let p = "4242 (quay grasp (x)) S 1 2 3 4 5 6 7 8 9 10 250 50 0 0 20 0 9 0 100 200 300";
            assert_eq!(process_from(p), Some(3.0));
            assert!(process_s(std::process::id()).is_some());
            assert!(machine_busy_s().unwrap() > 0.0);
        }
    }
}
