//! Small helpers shared by the binaries.

use std::path::Path;

use crate::Error;

/// Writes `bytes` to `path` through `lfd-fs`: an exclusive temporary beside
/// it (a unique name created with `O_EXCL | O_NOFOLLOW`, so a planted link
/// is never followed), synced, then renamed onto `path`. A crash leaves the
/// old file or the new one, never half of one; a failure removes the
/// temporary and names `path`.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    lfd_fs::write_atomically(path, bytes).map_err(|e| match e {
        lfd_fs::Error::Io { path, op, source } => Error::File {
            path,
            what: op,
            // The reason in words ("the disk is full"), no "(os error N)".
            source: std::io::Error::new(source.kind(), lfd_fs::describe_io(&source)),
        },
        other => Error::File {
            path: path.to_path_buf(),
            what: "writing",
            source: std::io::Error::other(other.to_string()),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hidden(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.') || n.ends_with(".tmp"))
            .collect()
    }

    #[test]
    fn replaces_the_file_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("lfd-robot-util-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("s.json");
        write_file_atomically(&p, b"one").expect("write");
        write_file_atomically(&p, b"two").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"two");
        assert!(hidden(&dir).is_empty(), "{:?}", hidden(&dir));
        let e = write_file_atomically(&dir.join("no/such/dir/x"), b"").expect_err("missing dir");
        assert!(e.to_string().contains("no/such/dir"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn a_link_planted_at_the_old_temporary_name_is_not_followed() {
        // The old writer created `<path>.tmp` with create-and-truncate: a
        // symlink planted there had its target overwritten.
        let dir = std::env::temp_dir().join(format!("lfd-robot-util-link-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, b"precious").expect("victim");
        let p = dir.join("summary.json");
        std::os::unix::fs::symlink(&victim, dir.join("summary.json.tmp")).expect("plant");
        write_file_atomically(&p, b"{}").expect("write");
        assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
        assert_eq!(std::fs::read(&p).expect("out"), b"{}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
