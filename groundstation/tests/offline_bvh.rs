//! The BVH export read back by an independent reader: the PyPI `bvh` package (in
//! scripts/requirements-test.txt) parses the file; forward kinematics written here in Python
//! from the parsed offsets and channels must reproduce the body model's own joints of every
//! frame (to the file's 6-decimal rounding).

use std::process::Command;

use aircap_body::motion::MotionClip;
use aircap_body::{BodyModel, Shape};
use aircap_groundstation::offline::bvh::{TimedPose, resample, write_bvh};

const CHECK: &str = r#"
import json, math, sys
from bvh import Bvh
bvh_path, joints_path = sys.argv[1], sys.argv[2]
with open(bvh_path) as f:
    mocap = Bvh(f.read())
expected = json.load(open(joints_path))
names = mocap.get_joints_names()
assert len(names) == len(expected["names"]), (names, expected["names"])
assert mocap.nframes == len(expected["joints_m"]), (mocap.nframes, len(expected["joints_m"]))
assert abs(mocap.frame_time - 1.0 / expected["fps"]) < 1e-6, mocap.frame_time

def mat(axis, deg):
    a = math.radians(deg); c, s = math.cos(a), math.sin(a)
    return {"X": [[1,0,0],[0,c,-s],[0,s,c]], "Y": [[c,0,s],[0,1,0],[-s,0,c]], "Z": [[c,-s,0],[s,c,0],[0,0,1]]}[axis]
def mul(a, b):
    return [[sum(a[i][k]*b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
def app(a, v):
    return [sum(a[i][k]*v[k] for k in range(3)) for i in range(3)]

worst = 0.0
for f in range(mocap.nframes):
    glob = {}
    for j, name in enumerate(names):
        off = [float(x) for x in mocap.joint_offset(name)]
        chans = mocap.joint_channels(name)
        vals = mocap.frame_joint_channels(f, name, chans)
        r = [[1,0,0],[0,1,0],[0,0,1]]
        pos = [0.0, 0.0, 0.0]
        for c, v in zip(chans, vals):
            if c.endswith("rotation"):
                r = mul(r, mat(c[0], v))
            else:
                pos["XYZ".index(c[0])] = v
        parent = mocap.joint_parent(name)
        if parent is None:
            g_r, g_p = r, [pos[i] + off[i] for i in range(3)]
        else:
            pr, pp = glob[parent.name]
            t = app(pr, off)
            g_r, g_p = mul(pr, r), [pp[i] + t[i] for i in range(3)]
        glob[name] = (g_r, g_p)
        e = expected["joints_m"][f][expected["names"].index(name)]
        worst = max(worst, max(abs(g_p[i] - e[i]) for i in range(3)))
print(f"frames {mocap.nframes} joints {len(names)} worst {worst:.2e}")
assert worst < 1e-4, worst
"#;

#[test]
fn the_bvh_reads_back_with_the_pypi_bvh_package_and_reproduces_the_joints() {
    let model = BodyModel::embedded_default();
    let clip = MotionClip::procedural_walk(1.2);
    let shape = Shape(vec![0.5; model.num_shape()]);
    // Irregular fitted frames (as from unsynchronised cameras), resampled to 25 fps.
    let mut poses = Vec::new();
    let mut t = 0.0;
    while t < 2.0 {
        let mut pose = clip.sample(t, aircap_body::motion::Playback::Loop);
        pose.root_translation_m.x += 0.3 * t;
        poses.push(TimedPose { time_s: t, pose });
        t += 0.03 + 0.04 * ((t * 7.0).sin().abs());
    }
    let fps = 25.0;
    let frames = resample(&poses, fps);
    assert!(frames.len() >= 45, "{}", frames.len());
    let text = write_bvh(&model, &shape, &frames, fps);
    let dir = tempfile::tempdir().unwrap();
    let bvh = dir.path().join("motion.bvh");
    std::fs::write(&bvh, &text).unwrap();
    let joints: Vec<Vec<[f64; 3]>> = frames
        .iter()
        .map(|p| model.joints(&p.pose, &shape).iter().map(|q| [q.x, q.y, q.z]).collect())
        .collect();
    let expected = dir.path().join("joints.json");
    std::fs::write(
        &expected,
        serde_json::to_vec(&serde_json::json!({
            "fps": fps,
            "names": model.joint_names(),
            "joints_m": joints,
        }))
        .unwrap(),
    )
    .unwrap();
    let script = dir.path().join("check.py");
    std::fs::write(&script, CHECK).unwrap();
    let out = Command::new("python3")
        .arg(&script)
        .arg(&bvh)
        .arg(&expected)
        .output()
        .expect("python3 must be installed (scripts/setup.sh)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("No module named 'bvh'"),
        "the PyPI `bvh` package is missing: pip install -r scripts/requirements-test.txt"
    );
    assert!(
        out.status.success(),
        "BVH check failed:\n{}\n{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    eprintln!("{}", String::from_utf8_lossy(&out.stdout));
}
