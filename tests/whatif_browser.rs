//! `whatif.html` in a real browser: headless Chromium driven over the DevTools protocol (its
//! `--remote-debugging-pipe`, so no extra crate), sliders moved with key presses, and the page's
//! numbers checked against `fsm`'s own outputs — the weights-only scenarios (belt use 90%, air
//! bags everywhere), a re-simulated vehicle variant and a step of the fleet-mix sweep, every
//! group and MAIS level, occupants and deaths.
//!
//! Without Chromium (`chromium`, `chromium-browser`, `google-chrome` on PATH, or
//! `$FSM_CHROMIUM`) the test skips with a notice; with `FSM_REQUIRE_BROWSER=1` (`.ci/run`) it
//! fails instead.

use crate::common;
use crate::common::columns;

use std::io::{BufRead, BufReader, Write};
use std::os::fd::FromRawFd;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use polars::prelude::*;
use serde_json::{json, Value};

fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("FSM_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    for dir in std::env::split_paths(&path) {
        for name in ["chromium", "chromium-browser", "google-chrome"] {
            let p = dir.join(name);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    if std::env::var("FSM_REQUIRE_BROWSER").as_deref() == Ok("1") {
        panic!("FSM_REQUIRE_BROWSER=1 but no chromium on PATH (apt-get install chromium)");
    }
    common::skipped("no chromium on PATH (FSM_REQUIRE_BROWSER=1 fails instead)");
    None
}

/// A browser over the DevTools pipe: NUL-terminated JSON messages on fds 3 (to it) and 4 (from it).
struct Cdp {
    child: std::process::Child,
    to: std::fs::File,
    from: BufReader<std::fs::File>,
    next: u64,
    session: Option<String>,
}

fn pipe() -> [i32; 2] {
    let mut fds = [0i32; 2];
    // SAFETY: a plain pipe2 call with a valid two-int buffer.
    let rc = unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) };
    assert_eq!(rc, 0, "pipe2 failed");
    fds
}

impl Cdp {
    fn launch(exe: &Path, profile: &Path) -> Cdp {
        use std::os::unix::process::CommandExt;
        let commands = pipe(); // we write [1], the browser reads [0] as fd 3
        let replies = pipe(); // the browser writes [1] as fd 4, we read [0]
                              // The browser's ends moved above 10 first: a pipe end that already is fd 3 or 4 would
                              // survive dup2 onto itself with its close-on-exec flag, and be closed at exec.
                              // SAFETY: fcntl F_DUPFD_CLOEXEC on descriptors we own; the originals are closed.
        let (c_read, r_write) = unsafe {
            let a = libc::fcntl(commands[0], libc::F_DUPFD_CLOEXEC, 10);
            let b = libc::fcntl(replies[1], libc::F_DUPFD_CLOEXEC, 10);
            assert!(a >= 10 && b >= 10, "fcntl failed");
            libc::close(commands[0]);
            libc::close(replies[1]);
            (a, b)
        };
        let mut cmd = std::process::Command::new(exe);
        cmd.args([
            "--headless=new",
            "--remote-debugging-pipe",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            "--allow-file-access-from-files",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("about:blank")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null());
        // SAFETY: only async-signal-safe dup2 calls between fork and exec; dup2 clears CLOEXEC
        // on the new descriptors, so exactly fds 3 and 4 reach the browser.
        unsafe {
            cmd.pre_exec(move || {
                if libc::dup2(c_read, 3) < 0 || libc::dup2(r_write, 4) < 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let child = cmd.spawn().expect("chromium starts");
        // SAFETY: the fds are ours and open; each becomes owned by exactly one File.
        let (to, from) = unsafe {
            libc::close(c_read);
            libc::close(r_write);
            (
                std::fs::File::from_raw_fd(commands[1]),
                std::fs::File::from_raw_fd(replies[0]),
            )
        };
        Cdp {
            child,
            to,
            from: BufReader::new(from),
            next: 1,
            session: None,
        }
    }

    fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next;
        self.next += 1;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = &self.session {
            msg["sessionId"] = json!(s);
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        self.to.write_all(&bytes).unwrap();
        loop {
            let mut buf = Vec::new();
            let n = self.from.read_until(0, &mut buf).unwrap();
            assert!(n > 0, "chromium closed the DevTools pipe");
            buf.pop();
            let v: Value = serde_json::from_slice(&buf).unwrap();
            if v["id"] == json!(id) {
                assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    fn eval(&mut self, expression: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": expression, "returnByValue": true}),
        );
        assert!(
            r.get("exceptionDetails").is_none(),
            "{expression}: {}",
            r["exceptionDetails"]
        );
        r["result"]["value"].clone()
    }

    /// A key press on the focused element (a range input moves one step, End/Home to its ends).
    fn key(&mut self, key: &str, code: u32) {
        for kind in ["keyDown", "keyUp"] {
            self.call(
                "Input.dispatchKeyEvent",
                json!({"type": kind, "key": key, "code": key, "windowsVirtualKeyCode": code,
                       "nativeVirtualKeyCode": code}),
            );
        }
    }

    fn focus(&mut self, id: &str) {
        self.eval(&format!("document.getElementById('{id}').focus(); true"));
    }
}

impl Drop for Cdp {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// (mode, vehicle, partner, mais) → (occupants, deaths) as the page shows them.
type Cells = std::collections::BTreeMap<(String, String, String, i64), (f64, f64)>;

fn page_cells(cdp: &mut Cdp) -> Cells {
    let text = cdp.eval(
        "JSON.stringify([...document.querySelectorAll('td[data-kind=occupants],td[data-kind=deaths]')]\
         .map(td => [td.dataset.kind, td.dataset.mode, td.dataset.vehicle, td.dataset.partner, \
         +td.dataset.mais, +td.dataset.value]))",
    );
    let rows: Vec<(String, String, String, String, i64, f64)> =
        serde_json::from_str(text.as_str().unwrap()).unwrap();
    let mut out = Cells::new();
    for (kind, m, v, w, k, x) in rows {
        let e = out.entry((m, v, w, k)).or_insert((f64::NAN, f64::NAN));
        if kind == "occupants" {
            e.0 = x;
        } else {
            e.1 = x;
        }
    }
    out
}

fn table_cells(df: &DataFrame) -> Cells {
    let s = |c: &str| columns::all_strs(df, c);
    let f = |c: &str| -> Vec<f64> {
        columns::f64s(df, c)
            .into_iter()
            .map(|v| v.unwrap_or(f64::NAN))
            .collect()
    };
    let (m, v, w) = (s("mode"), s("vehicle"), s("partner"));
    let k = columns::all_i64s(df, "mais");
    let (occ, deaths) = (f("expected_occupants"), f("expected_deaths"));
    (0..df.height())
        .map(|i| {
            (
                (m[i].clone(), v[i].clone(), w[i].clone(), k[i]),
                (occ[i], deaths[i]),
            )
        })
        .collect()
}

fn assert_same(what: &str, page: &Cells, table: &Cells) {
    assert_eq!(
        page.len(),
        table.len(),
        "{what}: the page has {} rows, the table {}",
        page.len(),
        table.len()
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0);
    let mut worst = 0.0f64;
    for (key, (o, d)) in table {
        let (po, pd) = page
            .get(key)
            .unwrap_or_else(|| panic!("{what}: the page lacks {key:?}"));
        assert!(
            close(*po, *o),
            "{what} {key:?}: page {po} occupants, fsm {o}"
        );
        assert!(close(*pd, *d), "{what} {key:?}: page {pd} deaths, fsm {d}");
        worst = worst.max((po - o).abs() / o.abs().max(1.0));
    }
    eprintln!(
        "{what}: {} group × level rows agree (largest relative difference {worst:.1e})",
        table.len()
    );
}

fn state(cdp: &mut Cdp) -> Value {
    serde_json::from_str(cdp.eval("document.body.dataset.state").as_str().unwrap()).unwrap()
}

#[test]
fn the_what_if_page_recomputes_the_scenarios_as_fsm_does() {
    let Some(exe) = chromium() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let pipeline = common::small_pipeline(tmp.path(), 500);
    // a third scenario: air bags in every seat
    std::fs::write(
        tmp.path().join("bags.toml"),
        "base = \"small.toml\"\nname = \"bags\"\n[harm.weights]\nairbag_rate = 1.0\n",
    )
    .unwrap();
    let text = std::fs::read_to_string(&pipeline).unwrap().replace(
        "scenarios = [\"belts.toml\", \"stiff.toml\"]",
        "scenarios = [\"belts.toml\", \"stiff.toml\", \"bags.toml\"]",
    );
    std::fs::write(&pipeline, text).unwrap();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fsm"))
        .args(["run", "--quiet"])
        .arg(&pipeline)
        .status()
        .unwrap();
    assert!(status.success());
    let out = tmp.path().join("out");
    let page = out.join("whatif.html");
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(
        !html.contains("src=\"http") && !html.contains("href=\"http"),
        "the page must be offline"
    );

    let t0 = Instant::now();
    let mut cdp = Cdp::launch(&exe, &tmp.path().join("profile"));
    let target = cdp.call("Target.createTarget", json!({"url": "about:blank"}));
    let session = cdp.call(
        "Target.attachToTarget",
        json!({"targetId": target["targetId"], "flatten": true}),
    );
    cdp.session = Some(session["sessionId"].as_str().unwrap().to_string());
    cdp.call(
        "Emulation.setFocusEmulationEnabled",
        json!({"enabled": true}),
    );
    cdp.call(
        "Page.navigate",
        json!({"url": format!("file://{}", page.display())}),
    );
    let deadline = Instant::now() + Duration::from_secs(60);
    while cdp.eval("window.fsmWhatIfReady === true") != json!(true) {
        assert!(Instant::now() < deadline, "the page did not get ready");
        std::thread::sleep(Duration::from_millis(100));
    }
    let loaded = t0.elapsed();
    let read = |f: &str| fsm::table::read_parquet(out.join(f)).unwrap();

    // As loaded: the run itself.
    assert_same(
        "baseline",
        &page_cells(&mut cdp),
        &table_cells(&read("harm.parquet")),
    );

    // Belt use 90%: End, then ten steps down.
    cdp.focus("belt");
    cdp.key("End", 35);
    for _ in 0..10 {
        cdp.key("ArrowLeft", 37);
    }
    assert_eq!(state(&mut cdp)["belt"].as_f64(), Some(0.9));
    assert_same(
        "belt use 90%",
        &page_cells(&mut cdp),
        &table_cells(&read("scenarios/belts/harm.parquet")),
    );

    // Air bags everywhere.
    cdp.eval("document.getElementById('reset').click(); true");
    cdp.focus("airbag");
    cdp.key("End", 35);
    assert_eq!(state(&mut cdp)["airbag"].as_f64(), Some(1.0));
    assert_eq!(state(&mut cdp)["belt"], Value::Null);
    assert_same(
        "air bags everywhere",
        &page_cells(&mut cdp),
        &table_cells(&read("scenarios/bags/harm.parquet")),
    );

    // The re-simulated vehicles (LTV stiffness ×0.85), chosen with the keyboard.
    cdp.eval("document.getElementById('reset').click(); true");
    cdp.focus("variant");
    cdp.key("ArrowDown", 40);
    assert_eq!(state(&mut cdp)["variant"], json!("stiff"));
    assert_same(
        "LTV stiffness ×0.85",
        &page_cells(&mut cdp),
        &table_cells(&read("scenarios/stiff/harm.parquet")),
    );

    // 30% LTVs: Home, then thirty steps up; against that step of the fleet-mix sweep.
    cdp.eval("document.getElementById('reset').click(); true");
    cdp.focus("ltv");
    cdp.key("Home", 36);
    for _ in 0..30 {
        cdp.key("ArrowRight", 39);
    }
    assert_eq!(state(&mut cdp)["ltv"].as_f64(), Some(0.3));
    let sweep = read("fleet_mix.parquet")
        .lazy()
        .filter(col("ltv_share").eq(lit(0.3)))
        .collect()
        .unwrap();
    assert_eq!(sweep.height(), 91);
    assert_same("30% LTVs", &page_cells(&mut cdp), &table_cells(&sweep));
    eprintln!(
        "headless Chromium: page ready after {:.2} s, all checks done after {:.2} s",
        loaded.as_secs_f64(),
        t0.elapsed().as_secs_f64()
    );
}
