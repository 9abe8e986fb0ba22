//! Stamps `atoc --version` with the commit the binary was built from, so what a binary wrote
//! (scripts/reproduce.sh's tables) names the code that ran, not the checkout it ran in.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git").args(args).output().ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn main() {
    // Outside a git checkout (a source tarball, a Docker context without .git) there is no
    // commit to name; cargo then reruns this script whenever the package's files change.
    let commit = git(&["rev-parse", "--short", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!("cargo:rustc-env=ATOC_COMMIT={commit}");
    let dirs = [
        git(&["rev-parse", "--absolute-git-dir"]),
        git(&["rev-parse", "--path-format=absolute", "--git-common-dir"]),
    ];
    for dir in dirs.into_iter().flatten() {
        // A commit moves HEAD (detached) or the branch it points to (a loose ref or packed-refs).
        for f in ["HEAD", "refs/heads", "packed-refs"] {
            let p = Path::new(&dir).join(f);
            if p.exists() {
                println!("cargo:rerun-if-changed={}", p.display());
            }
        }
    }
}
