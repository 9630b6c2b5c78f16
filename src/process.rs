//! This process as seen on shared storage: its host and pid, written into claims and
//! into the names of files in the making, so that a leftover of a dead process can be
//! told from another replica's write in progress.

use std::path::Path;
use std::time::Duration;

/// This machine's name (a pod's, in a cluster).
pub fn host_name() -> &'static str {
    static NAME: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    NAME.get_or_init(|| {
        let name = std::fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|s| s.trim().to_string())
            .or_else(|_| std::env::var("HOSTNAME"))
            .unwrap_or_default();
        // Only what is safe in a file name (and never the tag separator `~`).
        name.chars()
            .filter(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '.' | '_'))
            .collect()
    })
}

/// Whether a process of this host with that pid runs (Linux: its /proc entry).
pub fn alive_here(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// `~{host}~{pid}`: appended to the names of temporary files and directories.
pub fn writer_tag() -> String {
    format!("~{}~{}", host_name(), std::process::id())
}

/// How old an entry of another host must be before it counts as left behind (no write
/// takes that long; a younger one may be in progress there).
const FOREIGN_AGE: Duration = Duration::from_secs(3600);

/// Whether the temporary entry at `path` was left behind by its writer: one named with
/// this host's tag is if its process is gone (or has this process's pid: then it was a
/// predecessor's, as a restarted container's pid 1); any other once an hour old.
pub fn left_behind(path: &Path) -> bool {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut parts = name.split('~').skip(1);
    if let (Some(host), Some(pid)) = (parts.next(), parts.next()) {
        if host == host_name() {
            if let Ok(pid) = pid.parse::<u32>() {
                return pid == std::process::id() || !alive_here(pid);
            }
        }
    }
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t.elapsed().is_ok_and(|age| age > FOREIGN_AGE))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dead_local_writers_leftover_goes_a_live_or_foreign_ones_stays() {
        let dir = tempfile::tempdir().unwrap();
        let mk = |name: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, b"x").unwrap();
            p
        };
        let host = host_name();
        // pid 1 lives on every Linux host; u32::MAX never does.
        let live = mk(&format!(".meta.json.tmp~{host}~1~0"));
        let dead = mk(&format!(".meta.json.tmp~{host}~{}~0", u32::MAX));
        let mine = mk(&format!(".meta.json.tmp{}~0", writer_tag()));
        let foreign = mk(".meta.json.tmp~elsewhere~7~0");
        let untagged = mk(".meta.json.tmp7-0");
        assert!(!left_behind(&live) || std::process::id() == 1);
        assert!(left_behind(&dead));
        assert!(left_behind(&mine), "a predecessor with this pid");
        assert!(!left_behind(&foreign), "young, of another host");
        assert!(!left_behind(&untagged));
        assert!(!writer_tag().trim_start_matches('~').contains("~~"));
    }
}
