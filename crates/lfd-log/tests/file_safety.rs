//! Nothing a user types destroys data: temporaries never follow a planted
//! link, an output that is an input is refused, a full disk removes its own
//! temporary and says so, inputs that are not regular files are refused at
//! once, and a file that is not MCAP is called that.

mod common;

use std::io::{BufReader, Cursor, Seek, SeekFrom, Write};
use std::path::Path;
use std::time::{Duration, Instant};

use common::{TempDir, meta, numbered_frame};
use lfd_log::{
    Direction, LogError, LogWriter, WriterOptions, export_candump, format_candump_line,
    import_candump, import_candump_stream, info, partial_path, recover,
};

/// A finished log of `n` numbered frames at 1 kHz.
fn write_log(path: &Path, n: u32) {
    let mut w = LogWriter::create(path, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    for i in 0..n {
        let t = 1_700_000_000_000_000_000 + u64::from(i) * 1_000_000;
        w.write_can(Direction::Rx, iface, t, &numbered_frame(i))
            .expect("write");
        w.tick(t).expect("tick");
    }
    w.finish().expect("finish");
}

/// A candump capture of `n` numbered frames.
fn write_capture(path: &Path, n: u32) {
    let mut text = String::new();
    for i in 0..n {
        text.push_str(&format_candump_line(
            1_700_000_000_000_000_000 + u64::from(i) * 1_000_000,
            "can0",
            &numbered_frame(i),
        ));
        text.push('\n');
    }
    std::fs::write(path, text).expect("capture");
}

/// Names in `dir` other than `keep`.
fn others(dir: &Path, keep: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| !keep.contains(&n.as_str()))
        .collect();
    v.sort();
    v
}

/// Plants links to `victim` under every temporary name the old code used
/// for `target` and under the first exclusive names of this process.
fn plant_links(dir: &Path, target: &str, victim: &Path) {
    for suffix in [".recovering", ".tmp", ".partial"] {
        let _ = std::os::unix::fs::symlink(victim, dir.join(format!("{target}{suffix}")));
    }
    let pid = std::process::id();
    for n in 0..64 {
        let _ = std::os::unix::fs::symlink(victim, dir.join(format!(".{target}.{pid}.{n}.tmp")));
    }
}

#[test]
fn planted_symlinks_never_redirect_an_output() {
    let dir = TempDir::new("symlinks");
    let d = dir.path("");
    let victim = dir.path("victim.txt");
    std::fs::write(&victim, b"precious").expect("victim");
    let log = dir.path("in.mcap");
    write_log(&log, 300);

    // recover (was `OUT.recovering`).
    plant_links(&d, "r.mcap", &victim);
    recover(&log, &dir.path("r.mcap")).expect("recover past the links");
    // export-candump (was `OUT.tmp`).
    plant_links(&d, "e.log", &victim);
    export_candump(&log, &dir.path("e.log")).expect("export past the links");
    // import-candump (was `OUT.partial`).
    let capture = dir.path("c.log");
    write_capture(&capture, 100);
    plant_links(&d, "i.mcap", &victim);
    import_candump(&capture, &dir.path("i.mcap"), &meta()).expect("import past the links");
    assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
    for out in ["r.mcap", "e.log", "i.mcap"] {
        let m = dir.path(out).symlink_metadata().expect("output");
        assert!(m.file_type().is_file(), "{out} is a regular file");
    }

    // The recorder's own `.partial` convention: a planted link is refused,
    // not followed, and named as what it is.
    let rec = dir.path("rec.mcap");
    std::os::unix::fs::symlink(&victim, partial_path(&rec)).expect("link");
    let e = LogWriter::create(&rec, &meta(), WriterOptions::default()).expect_err("link");
    let text = e.to_string();
    assert!(text.contains("symbolic link"), "{text}");
    assert!(!text.contains("did not finish"), "{text}");
    assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
}

#[test]
fn outputs_that_name_their_input_are_refused_and_nothing_is_written() {
    let dir = TempDir::new("same-file");
    let log = dir.path("x.mcap");
    write_log(&log, 200);
    let before = std::fs::read(&log).expect("read");
    std::os::unix::fs::symlink(&log, dir.path("link.mcap")).expect("symlink");
    for out in [log.clone(), dir.path("link.mcap"), dir.path("./x.mcap")] {
        let e = export_candump(&log, &out).expect_err("same file");
        assert!(e.to_string().contains("same file"), "{e}");
        let e = recover(&log, &out).expect_err("same file");
        assert!(e.to_string().contains("same file"), "{e}");
    }
    assert_eq!(std::fs::read(&log).expect("read"), before);

    let capture = dir.path("s.log");
    write_capture(&capture, 50);
    let text = std::fs::read(&capture).expect("read");
    let e = import_candump(&capture, &capture, &meta()).expect_err("same file");
    assert!(e.to_string().contains("same file"), "{e}");
    assert_eq!(std::fs::read(&capture).expect("read"), text);
    assert_eq!(
        others(&dir.path(""), &["x.mcap", "link.mcap", "s.log"]),
        Vec::<String>::new()
    );
}

/// A sink that takes `room` bytes, then fails as a full disk does.
#[derive(Debug)]
struct FullAfter {
    inner: Cursor<Vec<u8>>,
    room: usize,
}

impl Write for FullAfter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let used = self.inner.get_ref().len();
        if used + buf.len() > self.room {
            return Err(std::io::Error::from_raw_os_error(28)); // ENOSPC
        }
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Seek for FullAfter {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

#[test]
fn a_full_disk_is_said_plainly_by_the_import() {
    let dir = TempDir::new("full-inject");
    let capture = dir.path("big.log");
    write_capture(&capture, 20_000);
    let file = std::fs::File::open(&capture).expect("open");
    let sink = FullAfter {
        inner: Cursor::new(Vec::new()),
        room: 16 * 1024,
    };
    let e = import_candump_stream(
        BufReader::new(file),
        &capture,
        sink,
        &dir.path("out.mcap"),
        &meta(),
        &[],
    )
    .expect_err("the disk fills");
    assert!(e.is_disk_full(), "{e}");
    let text = e.to_string();
    assert!(text.contains("the disk is full"), "{text}");
    assert!(text.contains("out.mcap"), "{text}");
    says_disk_full_once(&e);
    assert!(!text.contains("os error"), "{text}");
}

/// The error and its sources, as a binary printing the chain shows them.
fn chain_text(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// Says the disk is full exactly once, through the whole chain.
fn says_disk_full_once(e: &LogError) {
    let text = chain_text(e).to_lowercase();
    assert_eq!(text.matches("no space left").count(), 1, "{text}");
    assert!(!text.contains("os error"), "{text}");
}

/// Mounts a 64 KiB tmpfs at `dir` (root only); `false` when that is not
/// possible here.
fn mount_small_tmpfs(dir: &Path) -> bool {
    std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
        .arg(dir)
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn a_full_disk_import_leaves_nothing_and_the_next_import_is_not_refused() {
    let dir = TempDir::new("full-tmpfs");
    let small = dir.path("small");
    std::fs::create_dir_all(&small).expect("mkdir");
    if !mount_small_tmpfs(&small) {
        eprintln!(
            "SKIPPED the tmpfs half of the disk-full test: cannot mount a tmpfs here (needs \
             root); a_full_disk_is_said_plainly_by_the_import covers the message"
        );
        return;
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&small);
    let capture = dir.path("big.log");
    write_capture(&capture, 60_000);
    let out = small.join("imported.mcap");
    let e = import_candump(&capture, &out, &meta()).expect_err("64 KiB is too small");
    assert!(e.is_disk_full(), "{e}");
    says_disk_full_once(&e);
    assert!(e.to_string().contains("the disk is full"), "{e}");
    assert!(
        !e.to_string().contains(".tmp"),
        "names the output, not a temporary: {e}"
    );
    assert_eq!(
        others(&small, &[]),
        Vec::<String>::new(),
        "nothing left behind"
    );
    // The next import is not refused as "an earlier recording".
    let fits = dir.path("small.log");
    write_capture(&fits, 20);
    let report = import_candump(&fits, &out, &meta()).expect("a small import fits");
    assert_eq!(report.frames, 20);

    // export-candump on the same full disk: same message, nothing left.
    let log = dir.path("big.mcap");
    import_candump(&capture, &log, &meta()).expect("import elsewhere");
    std::fs::remove_file(&out).expect("rm");
    let e = export_candump(&log, &small.join("big.log")).expect_err("too small");
    assert!(e.is_disk_full(), "{e}");
    says_disk_full_once(&e);
    assert_eq!(others(&small, &[]), Vec::<String>::new());
}

#[test]
fn an_import_is_never_blocked_by_nor_touches_a_recordings_partial() {
    let dir = TempDir::new("partial-kept");
    let capture = dir.path("c.log");
    write_capture(&capture, 20);
    let out = dir.path("o.mcap");
    std::fs::write(partial_path(&out), b"a crashed recording").expect("partial");
    import_candump(&capture, &out, &meta()).expect("import");
    assert_eq!(
        std::fs::read(partial_path(&out)).expect("partial"),
        b"a crashed recording"
    );
}

fn make_fifo(path: &Path) {
    let status = std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .expect("mkfifo");
    assert!(status.success());
}

#[test]
fn inputs_that_are_not_regular_files_are_refused_at_once() {
    let dir = TempDir::new("fifo");
    let fifo = dir.path("pipe.mcap");
    make_fifo(&fifo);
    let start = Instant::now();
    let expect_refusal = |e: LogError, what: &str| {
        let text = e.to_string();
        assert!(
            text.contains("FIFO") && text.contains("pipe.mcap"),
            "{what}: {text}"
        );
    };
    expect_refusal(info(&fifo).expect_err("info"), "info");
    expect_refusal(
        recover(&fifo, &dir.path("r.mcap")).expect_err("recover"),
        "recover",
    );
    expect_refusal(
        export_candump(&fifo, &dir.path("e.log")).expect_err("export"),
        "export",
    );
    expect_refusal(
        import_candump(&fifo, &dir.path("i.mcap"), &meta()).expect_err("import"),
        "import",
    );
    let e = info(Path::new("/dev/null")).expect_err("device");
    assert!(e.to_string().contains("character device"), "{e}");
    assert!(start.elapsed() < Duration::from_secs(5), "nothing hung");
    assert_eq!(others(&dir.path(""), &["pipe.mcap"]), Vec::<String>::new());
}

#[test]
fn empty_and_random_files_are_called_not_mcap_once() {
    let dir = TempDir::new("not-mcap");
    let cases: [(&str, Vec<u8>, &str); 3] = [
        ("empty.mcap", vec![], "the file is empty: not an MCAP file"),
        (
            "short.mcap",
            b"\x89MC".to_vec(),
            "too short to hold the MCAP magic",
        ),
        (
            "random.mcap",
            (0..70_000u32)
                .map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8)
                .collect(),
            "not an MCAP file",
        ),
    ];
    for (name, bytes, said) in cases {
        let path = dir.path(name);
        std::fs::write(&path, &bytes).expect("write");
        for e in [
            info(&path).map(|_| ()).expect_err("info"),
            recover(&path, &dir.path("out.mcap"))
                .map(|_| ())
                .expect_err("recover"),
        ] {
            let text = e.to_string();
            assert!(text.contains(said), "{name}: {text}");
            assert!(!text.contains("not finished"), "{name}: {text}");
            assert!(!text.contains("crash"), "{name}: {text}");
            assert_eq!(text.matches(name).count(), 1, "{name}: path once: {text}");
            assert!(
                !text.contains("at byte") && !text.contains("before byte"),
                "{name}: no offset for a non-MCAP file: {text}"
            );
        }
    }
}
