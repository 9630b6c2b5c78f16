//! What interrupted writers leave in a store's directory: `.incoming-*` groups (see
//! [`super::Backend::put_all`]) and the temporary files of atomic writes, each named
//! with its writer's host and pid. Removed at start — only where the writer is gone:
//! another replica's write may be in progress (see `process::left_behind`).

use std::path::Path;

/// Removes the leftovers in `dir` (a store's `sessions/` or `jobs/`): `.incoming-*`
/// folders, and temporary files in each entry's folder and its `subs` folders.
pub fn remove(dir: &Path, subs: &[&str]) -> std::io::Result<()> {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e),
    };
    for e in entries {
        let e = e?;
        if e.file_name().to_string_lossy().starts_with(".incoming-") {
            if crate::process::left_behind(&e.path()) {
                let _ = std::fs::remove_dir_all(e.path());
            }
        } else if e.path().is_dir() {
            remove_temps(&e.path());
            for sub in subs {
                remove_temps(&e.path().join(sub));
            }
        }
    }
    Ok(())
}

/// Removes `.NAME.tmp~HOST~PID~SEQ` files (see `write_atomic`) their writer left in `dir`.
fn remove_temps(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if n.starts_with('.') && n.contains(".tmp") && crate::process::left_behind(&e.path()) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
