//! MAVLink conformance of `aircap-hil` against an independent implementation: pymavlink drives
//! MAV 1 through arm (refused without GPS fix, then accepted), GUIDED, takeoff to 8 m, a
//! SET_POSITION_TARGET_LOCAL_NED point and LAND, asserting reported positions
//! (`scripts/hil_pymavlink_client.py`). CI installs pymavlink from scripts/requirements-test.txt.

use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use aircap_tests::{ChildGuard, bin_path, workspace_root};

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("a free UDP port on 127.0.0.1")
}

#[test]
fn pymavlink_flies_arm_guided_takeoff_goto_land() {
    let root = workspace_root();
    // python3 and pymavlink are prerequisites of the test command (scripts/setup.sh installs
    // them): missing, the test fails naming the fix rather than passing without a check.
    let python = "python3";
    let version = Command::new(python).arg("--version").output();
    assert!(
        version.as_ref().is_ok_and(|o| o.status.success()),
        "python3 is not runnable ({version:?}): install it (Debian: apt-get install python3 python3-pip) and run scripts/setup.sh"
    );
    let probe = Command::new(python)
        .args(["-c", "import pymavlink"])
        .output()
        .expect("running python3");
    assert!(
        probe.status.success(),
        "pymavlink is not importable: install it with `pip install -r scripts/requirements-test.txt` ({})",
        String::from_utf8_lossy(&probe.stderr)
    );
    let hil = bin_path("aircap-hil").unwrap();
    let ports = [free_udp_port(), free_udp_port(), free_udp_port()];
    let mut cmd = Command::new(hil);
    cmd.current_dir(&root)
        .args([
            "--speed",
            "2",
            "--no-zenoh",
            "--gps-fix-after-s",
            "16",
            "--duration",
            "400",
        ])
        .args(["--mavlink", &format!("1=udpin:127.0.0.1:{}", ports[0])])
        .args(["--mavlink", &format!("2=udpin:127.0.0.1:{}", ports[1])])
        .args(["--mavlink", &format!("3=udpin:127.0.0.1:{}", ports[2])])
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    let mut hil = ChildGuard::spawn("aircap-hil", &mut cmd).unwrap();
    let mut client = ChildGuard::spawn(
        "pymavlink client",
        Command::new(python)
            .current_dir(&root)
            .args(["scripts/hil_pymavlink_client.py", "--port", &ports[0].to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped()),
    )
    .unwrap();
    // Not a timing assertion: a guard so a broken link cannot hang CI forever.
    let deadline = Instant::now() + Duration::from_secs(240);
    let status = loop {
        if let Some(s) = client.child.try_wait().unwrap() {
            break Some(s);
        }
        if Instant::now() > deadline {
            break None;
        }
        assert!(hil.is_running(), "aircap-hil exited during the conformance run");
        std::thread::sleep(Duration::from_millis(200));
    };
    let mut out = String::new();
    let mut err = String::new();
    use std::io::Read;
    if let Some(mut o) = client.child.stdout.take() {
        let _ = o.read_to_string(&mut out);
    }
    if let Some(mut e) = client.child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    println!("{out}\n{err}");
    let status = status.unwrap_or_else(|| panic!("the pymavlink client did not finish within 240 s:\n{out}\n{err}"));
    assert!(status.success(), "pymavlink conformance failed:\n{out}\n{err}");
    assert!(out.lines().any(|l| l == "PASS"), "client did not report PASS:\n{out}");
}
