//! Where the headless Chromium is that `genu bench load` and the browser tests drive:
//! `$GENU_CHROMIUM` when set, else `chromium` or `chromium-browser` on `PATH` (Debian's
//! `chromium` package).

use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// `$GENU_CHROMIUM` if set (it must then be an executable file), else the first executable
/// `chromium` or `chromium-browser` on `PATH`.
pub fn find() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("GENU_CHROMIUM") {
        let p = PathBuf::from(p);
        return executable(&p).then_some(p);
    }
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser"].iter().find_map(|name| {
        std::env::split_paths(&path)
            .map(|d| d.join(name))
            .find(|p| executable(p))
    })
}

fn executable(p: &Path) -> bool {
    p.metadata()
        .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}
