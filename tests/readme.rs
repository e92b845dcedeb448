//! The README is a user's document held to the code: short, without a work log; its quick start
//! runs as written in a clean directory and leaves the files it lists. Every triax command in it
//! and in docs/ (code blocks and inline) names a real subcommand, real flags, values among the
//! flags' choices and known `--set` keys, and every relative link in them resolves.

use std::path::{Path, PathBuf};

mod common;

/// The README's length bar (issue 36: at most ~300 lines, 350 at the outside).
const MAX_LINES: usize = 350;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn readme() -> String {
    std::fs::read_to_string(root().join("README.md")).unwrap()
}

/// A fenced code block: its info string (`sh`, `text`, …), its body, and the heading above it.
struct Block {
    lang: String,
    body: String,
    section: String,
}

fn blocks(md: &str) -> Vec<Block> {
    let mut out = Vec::new();
    let mut section = String::new();
    let mut open: Option<Block> = None;
    for line in md.lines() {
        if let Some(b) = open.as_mut() {
            if line.trim_start().starts_with("```") {
                out.push(open.take().unwrap());
            } else {
                b.body.push_str(line);
                b.body.push('\n');
            }
        } else if let Some(lang) = line.trim_start().strip_prefix("```") {
            open = Some(Block {
                lang: lang.trim().to_string(),
                body: String::new(),
                section: section.clone(),
            });
        } else if line.starts_with('#') {
            section = line.trim_start_matches('#').trim().to_string();
        }
    }
    assert!(open.is_none(), "README: a code block is never closed");
    out
}

/// A commit hash: 7 to 40 lowercase hex digits with at least one digit and one letter.
fn is_hash(word: &str) -> bool {
    (7..=40).contains(&word.len())
        && word.chars().all(|c| matches!(c, '0'..='9' | 'a'..='f'))
        && word.chars().any(|c| c.is_ascii_digit())
        && word.chars().any(|c| c.is_ascii_lowercase())
}

/// A date as a work log writes it: YYYY-MM-DD.
fn is_date(word: &str) -> bool {
    let b = word.as_bytes();
    b.len() == 10
        && b[4] == b'-'
        && b[7] == b'-'
        && b.iter()
            .enumerate()
            .all(|(i, c)| i == 4 || i == 7 || c.is_ascii_digit())
}

/// The hashes and dates in `text`.
fn log_marks(text: &str) -> Vec<String> {
    let mut marks = Vec::new();
    for word in text.split(|c: char| !(c.is_ascii_alphanumeric() || c == '-')) {
        if is_date(word) {
            marks.push(word.to_string());
        } else {
            marks.extend(word.split('-').filter(|w| is_hash(w)).map(str::to_string));
        }
    }
    marks
}

/// The cells of a table row (`|` escaped as `\|` stays inside its cell).
fn cells(row: &str) -> Vec<String> {
    let inner = row.trim().trim_start_matches('|');
    let inner = inner.strip_suffix('|').unwrap_or(inner);
    let mut out = vec![String::new()];
    let mut prev = ' ';
    for c in inner.chars() {
        if c == '|' && prev != '\\' {
            out.push(String::new());
        } else {
            out.last_mut().unwrap().push(c);
        }
        prev = c;
    }
    out.iter().map(|c| c.trim().to_string()).collect()
}

/// Every hash or date in `md` outside a table's `provenance` column, with its line number.
fn work_log_outside_provenance(md: &str) -> Vec<(usize, String)> {
    let mut found = Vec::new();
    let mut provenance: Option<Option<usize>> = None; // Some(column) inside a table
    for (n, line) in md.lines().enumerate() {
        if !line.trim_start().starts_with('|') {
            provenance = None;
            found.extend(log_marks(line).into_iter().map(|m| (n + 1, m)));
            continue;
        }
        let row = cells(line);
        let column = *provenance.get_or_insert_with(|| {
            row.iter()
                .position(|c| c.eq_ignore_ascii_case("provenance"))
        });
        for (k, cell) in row.iter().enumerate() {
            if Some(k) != column {
                found.extend(log_marks(cell).into_iter().map(|m| (n + 1, m)));
            }
        }
    }
    found
}

#[test]
fn the_work_log_check_tells_provenance_from_prose() {
    let md = "text 6e64346 here\n\n| run | value | provenance |\n|---|---|---|\n\
              | a | 1 | 2026-12-23, 6e64346 |\n| b | 9cb5424 | – |\n\nsince 2026-12-13\n";
    let found = work_log_outside_provenance(md);
    let marks: Vec<&str> = found.iter().map(|(_, m)| m.as_str()).collect();
    assert_eq!(marks, ["6e64346", "9cb5424", "2026-12-13"], "{found:?}");
    assert!(!is_hash("1000000") && !is_hash("deadbeef") && is_hash("f03994b"));
}

#[test]
fn readme_is_short_and_carries_no_work_log() {
    let md = readme();
    let lines = md.lines().count();
    assert!(
        lines <= MAX_LINES,
        "README.md has {lines} lines, more than {MAX_LINES}: move reference text to docs/"
    );
    let found = work_log_outside_provenance(&md);
    assert!(
        found.is_empty(),
        "README.md names commits or dates outside a results table's provenance column \
         (a work log belongs in docs/): {found:?}"
    );
}

/// The shell command lines of `md` that run triax, as argument lists (`triax ARGS` or
/// `cargo run --release -- ARGS`), with continuations joined and comments dropped.
fn triax_commands(md: &str) -> Vec<Vec<String>> {
    let sh = blocks(md).into_iter().filter(|b| b.lang == "sh");
    sh.flat_map(|b| {
        let joined = b.body.replace("\\\n", " ");
        joined.lines().filter_map(triax_args).collect::<Vec<_>>()
    })
    .collect()
}

fn help(path: &[String]) -> String {
    let mut cmd = common::cli::triax(path);
    cmd.arg("--help");
    common::cli::output(cmd).expect_ok().stdout.clone()
}

/// The subcommands a help page lists under "Commands:".
fn subcommands(help: &str) -> Vec<String> {
    help.lines()
        .skip_while(|l| l.trim() != "Commands:")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .filter_map(|l| l.split_whitespace().next())
        .filter(|name| *name != "help")
        .map(str::to_string)
        .collect()
}

/// Whether `help` documents the flag `flag` (`--name`, not a longer flag that starts with it).
fn documents(help: &str, flag: &str) -> bool {
    help.match_indices(flag).any(|(i, _)| {
        let next = help[i + flag.len()..].chars().next();
        !matches!(next, Some(c) if c.is_ascii_alphanumeric() || c == '-' || c == '_')
    })
}

/// The words of a command line that runs triax (`triax ARGS` or `cargo run --release -- ARGS`),
/// with a usage line's brackets and escaped bars dropped (`[--sample F \\| --lammps-data F]`).
fn triax_args(line: &str) -> Option<Vec<String>> {
    let line = line.split(" #").next().unwrap().replace("\\|", "|");
    let words: Vec<String> = line
        .split_whitespace()
        .map(|w| w.trim_matches(|c| c == '[' || c == ']').to_string())
        .filter(|w| !w.is_empty() && w != "|")
        .collect();
    if words.first().map(String::as_str) == Some("triax") {
        Some(words[1..].to_vec())
    } else if words.starts_with(&["cargo", "run", "--release", "--"].map(String::from)) {
        Some(words[4..].to_vec())
    } else {
        None
    }
}

/// The triax command lines of a page: those of its code blocks (shell and indented), meant to
/// run as written, and those of its inline code spans (which may run over a line break), often
/// a command's name and the flag at hand alone.
struct PageCommands {
    blocks: Vec<Vec<String>>,
    spans: Vec<Vec<String>>,
}

fn page_commands(md: &str) -> PageCommands {
    let mut blocks = triax_commands(md);
    let (mut prose, mut fenced, mut after_break) = (String::new(), false, true);
    for line in md.lines() {
        let fence = line.trim_start().starts_with("```");
        fenced ^= fence;
        // An indented code block starts after a blank line (else it continues a paragraph).
        let code = !fenced && !fence && after_break && line.starts_with("    ");
        if code {
            blocks.extend(triax_args(line));
        }
        after_break = line.trim().is_empty() || code;
        // A code line is a paragraph break to the spans, whose backticks it must not pair.
        prose.push_str(if fence || fenced || code { "" } else { line });
        prose.push('\n');
    }
    let spans = prose.split('`').skip(1).step_by(2);
    let spans = spans
        .filter_map(|s| triax_args(&s.replace('\n', " ")))
        .collect();
    PageCommands { blocks, spans }
}

/// The flags a help page's usage line requires (`Usage: triax shear [OPTIONS] --sample <S>`).
fn required_flags(help: &str) -> Vec<String> {
    let usage = help
        .lines()
        .find(|l| l.starts_with("Usage: "))
        .unwrap_or("");
    usage
        .split_whitespace()
        .filter(|w| w.starts_with("--"))
        .map(str::to_string)
        .collect()
}

/// A placeholder where a name or value is due (`COMMAND`, `F`, `…`): not checked.
fn placeholder(word: &str) -> bool {
    word.contains('…') || word.contains('$') || !word.chars().any(|c| c.is_ascii_lowercase())
}

/// The choices `help` lists for `flag` (`[possible values: cpu, gpu, auto]`), if any.
fn choices(help: &str, flag: &str) -> Option<Vec<String>> {
    let line = help
        .lines()
        .find(|l| l.trim_start().starts_with(&format!("{flag} ")))?;
    let list = line.split("[possible values: ").nth(1)?.split(']').next()?;
    Some(list.split(", ").map(str::to_string).collect())
}

/// What is wrong with the triax commands of a page: a subcommand the CLI does not have, the
/// deprecated positional config, a code block's line without a required flag, and
/// [`flag_problems`].
fn command_problems(page: &str, commands: &PageCommands) -> Vec<String> {
    let mut pages = std::collections::HashMap::new();
    let mut page_of = |path: &[String]| -> String {
        pages
            .entry(path.to_vec())
            .or_insert_with(|| help(path))
            .clone()
    };
    let top = subcommands(&page_of(&[]));
    let mut problems = Vec::new();
    let blocks = commands.blocks.iter().map(|c| (true, c));
    for (whole, args) in blocks.chain(commands.spans.iter().map(|c| (false, c))) {
        let Some(first) = args.first() else {
            continue;
        };
        if !first.starts_with('-') && placeholder(first) {
            continue;
        }
        let shown = format!("{page}: `triax {}`", args.join(" "));
        let mut path = Vec::new();
        if !first.starts_with('-') {
            if !top.contains(first) {
                problems.push(format!("{shown}: no subcommand {first} in {top:?}"));
                continue;
            }
            path.push(first.clone());
        }
        let mut help_page = page_of(&path);
        while let Some(next) = args.get(path.len()) {
            if path.is_empty() || !subcommands(&help_page).contains(next) {
                break;
            }
            path.push(next.clone());
            help_page = page_of(&path);
        }
        // `triax shear F.toml` still runs, said deprecated: a page teaches the lasting form.
        if matches!(first.as_str(), "prepare" | "shear")
            && args[1..].first().is_some_and(|a| a.ends_with(".toml"))
        {
            problems.push(format!(
                "{shown}: the config as the first argument is deprecated: --config"
            ));
        }
        // A code block's line runs as written; a `…` stands for what it leaves out.
        if whole && !args.iter().any(|a| a.contains('…')) {
            for flag in required_flags(&help_page) {
                if !args
                    .iter()
                    .any(|a| a.split('=').next() == Some(flag.as_str()))
                {
                    problems.push(format!("{shown}: runs only with {flag}"));
                }
            }
        }
        problems.extend(flag_problems(&shown, &path, &help_page, args));
    }
    problems
}

/// What is wrong with the flags of `args` on the help page of `triax PATH`: one the page lacks, a
/// value none of its choices, a `--set` of a key `triax config` does not know.
fn flag_problems(shown: &str, path: &[String], help_page: &str, args: &[String]) -> Vec<String> {
    let mut problems = Vec::new();
    for (k, arg) in args.iter().enumerate().filter(|(_, a)| a.starts_with("--")) {
        let (name, inline) = match arg.split_once('=') {
            Some((n, v)) => (n, Some(v.to_string())),
            None => (arg.as_str(), None),
        };
        if !documents(help_page, name) {
            problems.push(format!(
                "{shown}: `triax {} --help` has no {name}",
                path.join(" ")
            ));
            continue;
        }
        let value = inline.or_else(|| args.get(k + 1).cloned());
        let value = value.filter(|v| !v.starts_with("--") && !placeholder(v));
        if let (Some(v), Some(allowed)) = (&value, choices(help_page, name)) {
            for one in v.split(['|', ',']).filter(|w| !w.is_empty()) {
                if !allowed.iter().any(|a| a == one) {
                    problems.push(format!("{shown}: {name} {one} is none of {allowed:?}"));
                }
            }
        }
        // Program stages are keys of the config's own [program] (docs/programs.md).
        let key = value
            .as_deref()
            .and_then(|v| v.split_once('='))
            .map(|(k, _)| k);
        if let Some(key) = key.filter(|k| name == "--set" && !k.starts_with("program.")) {
            let known = common::cli::output(common::cli::triax(["config", key])).ok();
            if !known {
                problems.push(format!("{shown}: `triax config {key}` knows no such key"));
            }
        }
    }
    problems
}

#[test]
fn every_readme_command_names_a_real_subcommand_and_real_flags() {
    let md = readme();
    let commands = triax_commands(&md);
    // The main job and the quick start are among them, so the check cannot pass on no commands.
    assert!(
        commands.iter().any(|c| c == &["paper"]),
        "README: the main job `cargo run --release -- paper` is missing from its shell blocks"
    );
    assert!(
        commands.len() >= 10,
        "README: only {} commands found",
        commands.len()
    );
    let problems = command_problems("README.md", &page_commands(&md));
    assert!(
        problems.is_empty(),
        "README commands out of step with the CLI:\n{}",
        problems.join("\n")
    );
}

/// The docs' command lines, in code blocks and inline, held to the CLI as the README's are: a
/// renamed flag, a dropped subcommand or a stale path name in docs/ is a defect a reader trips on.
#[test]
fn every_docs_command_names_a_real_subcommand_flags_and_choices() {
    let (mut checked, mut problems) = (0, Vec::new());
    for page in doc_pages().iter().filter(|p| !p.ends_with("README.md")) {
        let md = std::fs::read_to_string(page).unwrap();
        let commands = page_commands(&md);
        checked += commands.blocks.len() + commands.spans.len();
        let name = page.strip_prefix(root()).unwrap().display().to_string();
        problems.extend(command_problems(&name, &commands));
    }
    assert!(
        checked >= 100,
        "only {checked} commands found in docs/: is the reader broken?"
    );
    assert!(
        problems.is_empty(),
        "docs commands out of step with the CLI:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_page_reader_finds_commands_in_blocks_and_spans_and_the_checks_read_choices() {
    let md = "Run `triax shear --path\nctc|psc` or\n\n    triax paper --out D\n\n\
              ```sh\ntriax report A # note\n```\n\n```text\ntriax not-a-command\n```\n\
              and `triax bench [--sample F \\| --json F]`.\n";
    let found = page_commands(md);
    let joined = |c: &[Vec<String>]| c.iter().map(|c| c.join(" ")).collect::<Vec<_>>();
    assert_eq!(joined(&found.blocks), ["report A", "paper --out D"]);
    assert_eq!(
        joined(&found.spans),
        ["shear --path ctc|psc", "bench --sample F --json F"]
    );
    let usage = "Usage: triax shear [OPTIONS] --sample <SAMPLE> --out <OUT>\n";
    assert_eq!(required_flags(usage), ["--sample", "--out"]);
    let page = "      --backend <B>  Engine [default: auto] [possible values: cpu, gpu, auto]\n";
    assert_eq!(choices(page, "--backend").unwrap(), ["cpu", "gpu", "auto"]);
    assert!(placeholder("DIR") && placeholder("…") && !placeholder("ctc"));
}

#[test]
fn the_flag_check_refuses_a_prefix() {
    let page = "      --vtk-every <N>  snapshots\n      --set <KEY=VALUE>  override\n";
    assert!(documents(page, "--vtk-every") && documents(page, "--set"));
    assert!(!documents(page, "--vtk") && !documents(page, "--se"));
}

#[test]
fn readme_keeps_the_two_commands() {
    let md = readme();
    let sh: Vec<String> = blocks(&md)
        .into_iter()
        .filter(|b| b.lang == "sh")
        .flat_map(|b| b.body.lines().map(str::to_string).collect::<Vec<_>>())
        .collect();
    for command in ["cargo run --release -- paper", "cargo test --release"] {
        assert!(
            sh.iter()
                .any(|l| l.split(" #").next().unwrap().trim() == command),
            "README: the command `{command}` must stay, verbatim, in a shell block"
        );
    }
    assert!(
        md.contains("CI runs exactly"),
        "README: the line saying that CI runs exactly the test command is gone"
    );
}

/// The quick start: its command (the first shell block of the section), the lines it says appear
/// on screen (the first text block) and the files it says appear (the text block of paths).
struct QuickStart {
    args: Vec<String>,
    screen: Vec<String>,
    files: Vec<String>,
}

fn quick_start(md: &str) -> QuickStart {
    let section: Vec<Block> = blocks(md)
        .into_iter()
        .filter(|b| b.section == "Quick start")
        .collect();
    let sh = section
        .iter()
        .find(|b| b.lang == "sh")
        .expect("README: no shell block under ## Quick start");
    let args = triax_commands(&format!("```sh\n{}```\n", sh.body))
        .into_iter()
        .next()
        .expect("README: the quick start's block runs no triax command");
    let texts: Vec<&Block> = section.iter().filter(|b| b.lang == "text").collect();
    let listed = |b: &&&Block| {
        b.body
            .lines()
            .all(|l| l.trim().is_empty() || l.starts_with("out/"))
    };
    let files_block = texts
        .iter()
        .find(listed)
        .expect("README: no block of output paths under ## Quick start");
    let screen_block = texts
        .iter()
        .find(|b| !listed(b))
        .expect("README: no screen output under ## Quick start");
    QuickStart {
        args,
        screen: screen_block.body.lines().map(str::to_string).collect(),
        files: files_block
            .body
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .map(str::to_string)
            .collect(),
    }
}

/// What a screen line is about: the words before its first colon (`ctc`, `report`, …), or the
/// line's first three words where it has none.
fn screen_key(line: &str) -> String {
    match line.split_once(':') {
        Some((head, _)) => head.trim().to_string(),
        None => line
            .split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" "),
    }
}

#[test]
fn the_quick_start_runs_as_written_in_a_clean_directory() {
    let qs = quick_start(&readme());
    assert!(qs.files.len() >= 5, "README lists only {:?}", qs.files);
    let dir = common::cli::TempDir::new("readme-quick-start");
    // As a user would run it: no adapter named, so `auto` is the CPU engine unless a real GPU is
    // there.
    let mut cmd = common::cli::triax(&qs.args);
    cmd.current_dir(&dir);
    let out = common::cli::output(cmd);
    assert!(
        out.ok(),
        "the quick start `triax {}` failed (exit {}):\n{}\n{}",
        qs.args.join(" "),
        out.code,
        out.stdout,
        out.stderr
    );
    let stdout = &out.stdout;
    let missing: Vec<&String> = qs
        .files
        .iter()
        .filter(|f| !dir.join(Path::new(f.as_str())).is_file())
        .collect();
    assert!(
        missing.is_empty(),
        "the quick start left no {missing:?} in {}",
        dir.display()
    );
    let keys: Vec<String> = stdout.lines().map(screen_key).collect();
    for line in &qs.screen {
        let key = screen_key(line);
        assert!(
            keys.contains(&key),
            "the README's screen shows a line `{key}: …` that the quick start did not print:\n{stdout}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The relative link targets in `md` (images too), without fragments; links inside HTML
/// comments are not shown to a reader and are skipped.
fn relative_links(md: &str) -> Vec<String> {
    let mut text = String::new();
    let mut rest = md;
    while let Some(i) = rest.find("<!--") {
        text.push_str(&rest[..i]);
        rest = rest[i..].find("-->").map_or("", |j| &rest[i + j + 3..]);
    }
    text.push_str(rest);
    let mut out = Vec::new();
    for (i, _) in text.match_indices("](") {
        let target = &text[i + 2..];
        let Some(end) = target.find(')') else {
            continue;
        };
        let target = target[..end].trim();
        let is_url = target.contains("://") || target.starts_with("mailto:");
        if target.is_empty() || target.starts_with('#') || is_url {
            continue;
        }
        out.push(target.split('#').next().unwrap().to_string());
    }
    out
}

/// README.md and the pages of docs/.
fn doc_pages() -> Vec<PathBuf> {
    let mut pages = vec![root().join("README.md")];
    for e in std::fs::read_dir(root().join("docs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "md") {
            pages.push(p);
        }
    }
    pages.sort();
    pages
}

#[test]
fn every_relative_link_in_the_readme_and_docs_resolves() {
    let pages = doc_pages();
    let mut checked = 0;
    let mut broken = Vec::new();
    for page in &pages {
        let md = std::fs::read_to_string(page).unwrap();
        for link in relative_links(&md) {
            checked += 1;
            if !page.parent().unwrap().join(&link).exists() {
                broken.push(format!(
                    "{}: {link}",
                    page.strip_prefix(root()).unwrap().display()
                ));
            }
        }
    }
    assert!(
        checked >= 20,
        "only {checked} links found: is the link reader broken?"
    );
    assert!(
        broken.is_empty(),
        "links to files that do not exist:\n{}",
        broken.join("\n")
    );
}

#[test]
fn the_link_reader_skips_urls_anchors_and_comments() {
    let md = "[a](docs/a.md#x) ![b](b.png) [c](https://x.org/y) [d](#here)\n\
              <!-- [e](hidden.md) --> [f](../f.md)";
    assert_eq!(relative_links(md), ["docs/a.md", "b.png", "../f.md"]);
}
