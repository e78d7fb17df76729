use super::*;
use crate::scenario::{PersonConfig, TerrainConfig};
use crate::world::person::Person;
use crate::world::rng::stream_rng;
use aircap_body::BodyModel;
use aircap_protocol::frames::{CameraMount, enu_from_frd_euler};
use std::path::Path;

fn setup() -> (Terrain, PosedPerson) {
    let terrain = Terrain::new(TerrainConfig::default());
    let person = Person::new(
        &PersonConfig::default(),
        terrain,
        BodyModel::embedded_default(),
        &mut stream_rng(1, "person", 0),
        Path::new("/x"),
    );
    let posed = person.posed(1.0, 0);
    (terrain, posed)
}

/// A camera 8 m south of and 8 m above the person, pitched 45° down, facing north.
fn camera_south_of(p: &Vector3<f64>) -> CameraPose {
    let mount = CameraMount::pitched(45f64.to_radians(), 0.0, [0.0; 3]);
    mount.camera_pose(
        &Vector3::new(p.x, p.y - 8.0, p.z + 8.0),
        &enu_from_frd_euler(0.0, 0.0, 0.0),
    )
}

#[test]
fn the_person_is_drawn_where_its_joints_project() {
    let (terrain, posed) = setup();
    let k = Intrinsics::from_hfov(320, 240, 70f64.to_radians());
    let pose = camera_south_of(&posed.joints_enu_m[0]);
    let r = render(&Scene::new(&terrain, &posed), &k, &pose, 2);
    assert_eq!(r.rgb.len(), 320 * 240 * 3);
    let b = r.truth.person_box.expect("person in view");
    assert!(
        b.height_px() > 20.0 && b.width_px() > 5.0 && b.height_px() > b.width_px(),
        "{b:?}"
    );
    let inside = r.truth.joints_px.iter().flatten().filter(|j| {
        j[0] >= b.x_min_px - 3.0 && j[0] <= b.x_max_px + 3.0 && j[1] >= b.y_min_px - 3.0 && j[1] <= b.y_max_px + 3.0
    });
    assert_eq!(inside.count(), 24, "every joint projects inside the visible box");
    // The shirt is red: a pixel at the spine joint is reddish, a corner pixel is not.
    let spine = r.truth.joints_px[9].unwrap();
    let at = |x: usize, y: usize| &r.rgb[(y * 320 + x) * 3..(y * 320 + x) * 3 + 3];
    let c = at(spine[0].round() as usize, spine[1].round() as usize);
    assert!(c[0] as i32 > c[1] as i32 + 40, "shirt colour {c:?}");
    let g = at(5, 235);
    assert!(g[1] > g[2], "grass in the lower corner {g:?}");
}

#[test]
fn a_person_behind_the_camera_is_not_drawn_and_rendering_is_deterministic() {
    let (terrain, posed) = setup();
    let k = Intrinsics::from_hfov(160, 120, 70f64.to_radians());
    let mut pose = camera_south_of(&posed.joints_enu_m[0]);
    pose.position_enu_m.y += 30.0; // now north of the person, still facing north
    let r = render(&Scene::new(&terrain, &posed), &k, &pose, 1);
    assert!(r.truth.person_box.is_none());
    assert!(r.truth.joints_px.iter().all(|j| j.is_none()));
    // Band threading does not change the pixels.
    let r3 = render(&Scene::new(&terrain, &posed), &k, &pose, 3);
    assert_eq!(r.rgb, r3.rgb);
}

#[test]
fn png_encoding_round_trips() {
    let rgb: Vec<u8> = (0..16 * 8 * 3).map(|i| (i % 251) as u8).collect();
    let png = png_bytes(16, 8, &rgb).unwrap();
    let back = image::load_from_memory(&png).unwrap().to_rgb8();
    assert_eq!(back.into_raw(), rgb);
}
