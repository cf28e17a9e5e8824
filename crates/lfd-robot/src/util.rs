//! Small helpers shared by the binaries.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::Error;

/// Writes `bytes` to `<path>.tmp`, syncs it and renames it onto `path`, so a
/// crash leaves the old file or the new one, never half of one.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let file_err = |what: &'static str, p: &Path| {
        let p = p.to_path_buf();
        move |source| Error::File {
            path: p,
            what,
            source,
        }
    };
    let mut f = std::fs::File::create(&tmp).map_err(file_err("creating", &tmp))?;
    f.write_all(bytes).map_err(file_err("writing", &tmp))?;
    f.sync_all().map_err(file_err("syncing", &tmp))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(file_err("renaming into place", path))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temp() {
        let dir = std::env::temp_dir().join(format!("lfd-robot-util-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let p = dir.join("s.json");
        write_file_atomically(&p, b"one").expect("write");
        write_file_atomically(&p, b"two").expect("write");
        assert_eq!(std::fs::read(&p).expect("read"), b"two");
        assert!(!dir.join("s.json.tmp").exists());
        let e = write_file_atomically(&dir.join("no/such/dir/x"), b"").expect_err("missing dir");
        assert!(e.to_string().contains("no/such/dir"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
