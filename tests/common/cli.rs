//! The one harness for tests that drive the real binary: the command with the tests' environment,
//! run directories that clean up, bounded runs, waits for a log line or a file, and exit-code
//! assertions that print what the run said.
//!
//! No wait here depends on the machine's speed: each waits for an event (a line, a file, the
//! process's end) and only gives up at a bound far beyond any run the tests start on a loaded
//! 2-core machine, so that a hang fails with the run's log instead of stalling CI.

use std::ffi::OsStr;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

/// The repository root, where configs/ and tests/data/ are.
pub const ROOT: &str = env!("CARGO_MANIFEST_DIR");
/// The paper's config.
pub const PAPER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper.toml");
/// The committed 1000-sphere sample (tests/data/README.md says how it was made).
pub const SAMPLE1000: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/sample1000.bin");
/// A small, quick run: 125 spheres and a loose preparation (the first six words: `QUICK[..6]`),
/// then 0.1 % of shear with a row every 0.02 %.
pub const QUICK: [&str; 10] = [
    "--set",
    "sample.particles=125",
    "--set",
    "prepare.hold_steps=2000",
    "--set",
    "prepare.unbalanced_tolerance=0.01",
    "--set",
    "shear.max_axial_strain=0.001",
    "--set",
    "shear.output_interval=0.0002",
];
/// The binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_triax");

/// How long a wait for a log line or a file may take before the test fails: 10 minutes, some
/// hundred times what the slowest wait takes on a loaded 2-core machine.
pub const WAIT: Duration = Duration::from_secs(600);
/// How long one run may take before it is killed and the test fails: 30 minutes, some ten times
/// the slowest run the tests start (a GPU paper run on lavapipe) on a loaded 2-core machine.
pub const RUN_LIMIT: Duration = Duration::from_secs(1800);

/// `triax ARGS` on the CPU unless told (the caller's `TRIAX_ADAPTER` removed), no stdin.
pub fn triax<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Command {
    let mut c = Command::new(BIN);
    c.args(args)
        .env_remove("TRIAX_ADAPTER")
        .stdin(Stdio::null());
    if let Some(dir) = runtime_dir() {
        c.env("XDG_RUNTIME_DIR", dir);
    }
    c
}

/// Without XDG_RUNTIME_DIR a triax makes a private one, triax-runtime-PID, removed at its end;
/// the tests kill many of theirs, which would leave hundreds: one shared runtime directory for
/// every run the tests start instead (private to this user, as the drivers want it).
fn runtime_dir() -> Option<&'static Path> {
    use std::os::unix::fs::PermissionsExt;
    static DIR: std::sync::OnceLock<Option<PathBuf>> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
            return None;
        }
        let user = unsafe { libc::getuid() };
        let d = std::env::temp_dir().join(format!("triax-tests-runtime-{user}"));
        std::fs::create_dir_all(&d).ok()?;
        std::fs::set_permissions(&d, std::fs::Permissions::from_mode(0o700)).ok()?;
        Some(d)
    })
    .as_deref()
}

/// `triax ARGS` to spawn and watch: stdout dropped, stderr piped for a [`Log`].
pub fn triax_quiet<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Command {
    let mut c = triax(args);
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// [`triax_quiet`] started.
pub fn spawn<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Child {
    triax_quiet(args).spawn().expect("start triax")
}

/// Owned strings of `a`, for argument lists that grow.
pub fn strings(a: &[&str]) -> Vec<String> {
    a.iter().map(|s| s.to_string()).collect()
}

/// A finished run: its exit code (or 128 + the signal that ended it, as a shell says), its output.
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
    /// The command, for messages.
    pub what: String,
}

impl Run {
    pub fn ok(&self) -> bool {
        self.code == 0
    }

    /// Assert the exit code, printing the command and its stderr if it is another.
    pub fn expect_code(&self, code: i32) -> &Self {
        assert_eq!(self.code, code, "{}: {}", self.what, self.stderr);
        self
    }

    /// Assert a clean exit.
    pub fn expect_ok(&self) -> &Self {
        self.expect_code(0)
    }

    /// Assert that stderr holds `text`.
    pub fn says(&self, text: &str) -> &Self {
        assert!(
            self.stderr.contains(text),
            "{}: expected {text:?} in: {}",
            self.what,
            self.stderr
        );
        self
    }
}

/// `triax ARGS` run to its end (within [`RUN_LIMIT`]).
pub fn run<S: AsRef<OsStr>>(args: impl IntoIterator<Item = S>) -> Run {
    output(triax(args))
}

/// `cmd` (stdout and stderr piped whatever it said) run to its end within [`RUN_LIMIT`].
pub fn output(mut cmd: Command) -> Run {
    let what = describe(&cmd);
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    let stdout = drain(child.stdout.take());
    let stderr = drain(child.stderr.take());
    let status = wait_bounded(&mut child, RUN_LIMIT, &what);
    Run {
        code: exit_code(&status),
        stdout: stdout.join().unwrap(),
        stderr: stderr.join().unwrap(),
        what,
    }
}

fn describe(cmd: &Command) -> String {
    let args: Vec<_> = cmd.get_args().map(|a| a.to_string_lossy()).collect();
    format!("triax {}", args.join(" "))
}

/// Read all of `pipe` on a thread of its own (so that a full pipe never stalls the child).
fn drain(pipe: Option<impl Read + Send + 'static>) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        if let Some(mut p) = pipe {
            p.read_to_end(&mut bytes).ok();
        }
        String::from_utf8_lossy(&bytes).into_owned()
    })
}

/// Wait for `child` to end; past `bound` kill it and fail.
pub fn wait_bounded(child: &mut Child, bound: Duration, what: &str) -> ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t0.elapsed() > bound {
            child.kill().ok();
            child.wait().ok();
            panic!("{what} still ran after {bound:?}: killed");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The exit code, or 128 + the signal that ended the process, as a shell reports it.
pub fn exit_code(s: &ExitStatus) -> i32 {
    use std::os::unix::process::ExitStatusExt;
    s.code().unwrap_or_else(|| 128 + s.signal().unwrap_or(0))
}

/// Send `sig` to our own child.
pub fn signal(child: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid, not yet reaped.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

/// A spawned child's stderr, read line by line on a thread of its own, so that a wait for a line
/// is bounded even when the child logs nothing more.
pub struct Log {
    lines: Receiver<String>,
    /// Everything read so far.
    pub text: String,
}

impl Log {
    /// Take `child`'s (piped) stderr.
    pub fn of(child: &mut Child) -> Log {
        let err = child.stderr.take().expect("stderr piped");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            let mut r = BufReader::new(err);
            let mut line = Vec::new();
            // Read to the end even once nobody listens, so that the child never writes into a
            // closed pipe.
            while r.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
                let _ = tx.send(String::from_utf8_lossy(&line).into_owned());
                line.clear();
            }
        });
        Log {
            lines,
            text: String::new(),
        }
    }

    /// Read until a line holds `marker` (so that what comes next lands at a known point of the
    /// run, however fast the machine is): that line. Fails if the run ends first or after [`WAIT`].
    pub fn wait_for_line(&mut self, marker: &str) -> String {
        let deadline = Instant::now() + WAIT;
        loop {
            match self
                .lines
                .recv_timeout(deadline.saturating_duration_since(Instant::now()))
            {
                Ok(line) => {
                    self.text.push_str(&line);
                    if line.contains(marker) {
                        return line;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    panic!("no line held {marker:?} within {WAIT:?}: {}", self.text)
                }
                Err(RecvTimeoutError::Disconnected) => {
                    panic!("the run ended before logging {marker:?}: {}", self.text)
                }
            }
        }
    }

    /// The whole log, once the child has ended.
    pub fn rest(mut self) -> String {
        for line in self.lines.iter() {
            self.text.push_str(&line);
        }
        self.text
    }
}

/// Wait for `child` (whose stderr `log` reads) to end within [`RUN_LIMIT`]: the run, its stdout
/// if piped, its whole log as stderr.
pub fn finish_logged(mut child: Child, log: Log) -> Run {
    let stdout = drain(child.stdout.take());
    let status = wait_bounded(&mut child, RUN_LIMIT, "a watched triax run");
    Run {
        code: exit_code(&status),
        stdout: stdout.join().unwrap(),
        stderr: log.rest(),
        what: "a watched triax run".into(),
    }
}

/// Wait (polling every 20 ms, at most [`WAIT`]) until `ready` holds; fail naming `what` if it
/// never does.
pub fn wait_for(what: &str, mut ready: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !ready() {
        assert!(t0.elapsed() < WAIT, "{what}: not within {WAIT:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Wait until `path` exists while `child` runs: true if it appeared, false if the child ended first.
pub fn wait_for_file(path: &Path, child: &mut Child) -> bool {
    let mut ended = false;
    wait_for(&format!("{} to appear", path.display()), || {
        ended = !path.exists() && child.try_wait().unwrap().is_some();
        ended || path.exists()
    });
    !ended
}

/// An empty directory of its own under the temp dir, triax-NAME-PID, removed when dropped unless
/// the test failed (then it is kept, and named, for a look).
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        let d = std::env::temp_dir().join(format!("triax-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }

    /// The same name, not made: for a run directory that the run under test makes itself.
    pub fn unmade(name: &str) -> TempDir {
        let d = TempDir::new(name);
        std::fs::remove_dir(&d.0).unwrap();
        d
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// `self/name`, made: a directory for a run to find.
    pub fn dir(&self, name: &str) -> PathBuf {
        let p = self.0.join(name);
        std::fs::create_dir_all(&p).unwrap();
        p
    }

    /// `self/name` written with `text` (a config, a study file).
    pub fn write(&self, name: &str, text: impl AsRef<[u8]>) -> PathBuf {
        let p = self.0.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// `self/name` as a string, for argument lists.
    pub fn arg(&self, name: &str) -> String {
        self.0.join(name).to_string_lossy().into_owned()
    }
}

impl std::ops::Deref for TempDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for TempDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<OsStr> for TempDir {
    fn as_ref(&self) -> &OsStr {
        self.0.as_os_str()
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for a look: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A command line by its parts, so that a test names what it varies on one line:
/// `Args::new("paper").cpu().sets(&["sample.particles=300"]).out(&d)`.
#[derive(Clone, Debug)]
pub struct Args(Vec<String>);

impl Args {
    /// `triax COMMAND`.
    pub fn new(command: &str) -> Args {
        Args(vec![command.to_string()])
    }

    /// A positional argument (a study file).
    pub fn arg(mut self, value: impl AsRef<OsStr>) -> Args {
        self.0.push(value.as_ref().to_string_lossy().into_owned());
        self
    }

    /// `NAME VALUE` (`--sample`, a path).
    pub fn opt(mut self, name: &str, value: impl AsRef<OsStr>) -> Args {
        let value = value.as_ref().to_string_lossy().into_owned();
        self.0.extend([name.to_string(), value]);
        self
    }

    /// `--backend cpu`.
    pub fn cpu(self) -> Args {
        self.opt("--backend", "cpu")
    }

    /// `--set KEY=VALUE` for each of `kvs`.
    pub fn sets(self, kvs: &[&str]) -> Args {
        kvs.iter().fold(self, |a, kv| a.opt("--set", kv))
    }

    /// `--out OUT`.
    pub fn out(self, out: impl AsRef<OsStr>) -> Args {
        self.opt("--out", out)
    }
}

impl IntoIterator for Args {
    type Item = String;
    type IntoIter = std::vec::IntoIter<String>;
    fn into_iter(self) -> Self::IntoIter {
        self.0.into_iter()
    }
}

/// `--set KEY=VALUE` for each of `kvs`, as arguments.
pub fn sets<'a>(kvs: &[&'a str]) -> Vec<&'a str> {
    kvs.iter().flat_map(|kv| ["--set", kv]).collect()
}

/// `triax shear --config configs/paper.toml --sample SAMPLE --path PATH EXTRA… --out OUT`.
pub fn shear_of(sample: &str, path: &str, out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&[
        "shear", "--config", PAPER, "--sample", sample, "--path", path,
    ]);
    a.extend(strings(extra));
    a.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
    a
}

/// `triax prepare --config configs/paper.toml EXTRA… --out OUT`.
pub fn prepare_of(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut a = strings(&["prepare", "--config", PAPER]);
    a.extend(strings(extra));
    a.extend(["--out".to_string(), out.to_string_lossy().into_owned()]);
    a
}

/// `triax shear --config configs/paper.toml --sample tests/data/sample1000.bin --path ctc
/// --backend cpu EXTRA… --out OUT`: the tests' short CTC of the committed sample.
pub fn ctc_of_sample1000(out: &Path, extra: &[&str]) -> Vec<String> {
    shear_of(
        SAMPLE1000,
        "ctc",
        out,
        &[&["--backend", "cpu"], extra].concat(),
    )
}

/// `args` started silent and killed once `ckpt` holds a whole checkpoint (a run that ends before
/// it fails the test): a run cut after its first checkpoint.
pub fn killed_after_first_checkpoint<S: AsRef<OsStr>>(
    args: impl IntoIterator<Item = S>,
    ckpt: &Path,
) {
    let mut child = triax(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for("the run's first checkpoint", || {
        let ended = child.try_wait().unwrap();
        assert!(ended.is_none(), "the run ended before its first checkpoint");
        std::fs::read(ckpt).is_ok_and(|b| triax::checkpoint::decode(&b).is_ok())
    });
    child.kill().unwrap();
    child.wait().unwrap();
}

/// The `status` of the run directory `dir`'s summary.json.
pub fn status_of(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["status"].as_str().unwrap().to_string()
}
