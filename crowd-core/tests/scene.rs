//! Scenes: the TOML file (every layout kind, errors with their line), seeded layouts (same seed,
//! same bytes), walking speed matched to the clip's stride, the built-in default scene and its
//! scaling.

use crowd_core::frame::InstanceRecord;
use crowd_core::scene::default::{default_camera, plaza_radius, DEFAULT_INSTANCES};
use crowd_core::scene::{Scene, SceneError};
use proptest::prelude::*;
use std::path::Path;

const CHARACTERS: &str = r#"
[[character]]
name = "man"
procedural = "humanoid"
detail = 400

[[character]]
name = "dog"
procedural = "quadruped"
detail = 400
"#;

fn parse(text: &str) -> Result<Scene, SceneError> {
    Scene::from_toml(text, Path::new("test.toml"), Path::new("."))
}

fn bytes(s: &Scene) -> &[u8] {
    bytemuck::cast_slice::<InstanceRecord, u8>(&s.instances)
}

#[test]
fn every_layout_kind_and_explicit_instances() {
    let text = format!(
        r#"seed = 3
[camera]
position = [0.0, 1.7, -20.0]
target = [0.0, 1.0, 0.0]
fov_y = 50.0
width = 640
height = 360
[lod]
policy = "paper:100000:3"
budget = 50000
{CHARACTERS}
[[instance]]
character = "man"
position = [1.0, 0.0, 2.0]
heading = 90.0
clip = "walk"
walk = true
tint = [1.0, 0.5, 0.5]

[[instance]]
character = "dog"
position = [3.0, 0.0, 2.0]
walk_speed = 0.25

[[layout]]
kind = "grid"
rows = 3
columns = 4
spacing = 2.0
clips = ["idle"]

[[layout]]
kind = "random"
min = [-10.0, -10.0]
max = [10.0, 10.0]
count = 25
characters = ["dog"]

[[layout]]
kind = "columns"
center = [0.0, 30.0]
rows = 5
columns = 3
heading = 180.0
clips = ["walk"]

[[layout]]
kind = "plaza"
radius = 15.0
count = 40
ring = 10
ring_clips = ["idle"]
clear = [0.0, -12.0, 2.0]
clips = ["walk", "run", "idle"]
walk = true
scale = [0.8, 1.2]
"#
    );
    let s = parse(&text).unwrap();
    assert_eq!(s.instances.len(), 2 + 12 + 25 + 15 + 50);
    assert_eq!(s.camera.width, 640);
    assert!((s.camera.fov_y - 50f32.to_radians()).abs() < 1e-6);
    assert_eq!(s.lod.policy.to_string(), "paper:100000:3");
    assert_eq!(s.lod.budget, Some(50_000));
    let man = &s.characters[0];
    let i0 = &s.instances[0];
    assert_eq!(i0.clip as usize, man.clip_index("walk").unwrap());
    assert!((i0.heading - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert!(
        i0.walk_speed > 0.5,
        "a walking man moves: {}",
        i0.walk_speed
    );
    assert_eq!(i0.tint, [1.0, 0.5, 0.5, 1.0]);
    assert_eq!(s.instances[1].walk_speed, 0.25);
    // The random layout holds only dogs, inside its rectangle.
    for i in &s.instances[14..39] {
        assert_eq!(i.character, 1);
        assert!(i.position[0].abs() <= 10.0 && i.position[2].abs() <= 10.0);
    }
    // Columns march in step, facing their heading.
    let col = &s.instances[39..54];
    assert!(col
        .iter()
        .all(|i| i.time_offset == 0.0 && i.walk_speed > 0.0));
    assert!(col
        .iter()
        .all(|i| (i.heading - std::f32::consts::PI).abs() < 1e-5));
    // The plaza: the ring stands still facing the centre; no one in the clear circle.
    let plaza = &s.instances[54..];
    for i in &plaza[40..] {
        assert_eq!(i.walk_speed, 0.0);
        let d = glam::Vec2::new(i.position[0], i.position[2]);
        let facing = glam::Vec2::new(i.heading.sin(), i.heading.cos());
        assert!(facing.dot(-d.normalize()) > 0.999);
        assert_eq!(
            s.characters[i.character as usize].clips[i.clip as usize].name,
            "idle"
        );
    }
    for i in &plaza[..40] {
        let d = glam::Vec2::new(i.position[0], i.position[2] + 12.0).length();
        assert!(d >= 2.0 - 1e-4, "instance in the clear circle");
        assert!(glam::Vec2::new(i.position[0], i.position[2]).length() <= 15.0 + 1e-4);
    }
}

#[test]
fn walking_speed_matches_the_clips_stride() {
    let text = format!(
        r#"{CHARACTERS}
[[instance]]
character = "man"
position = [0.0, 0.0, 0.0]
clip = "walk"
walk = true
[[instance]]
character = "man"
position = [0.0, 0.0, 0.0]
clip = "walk"
walk = true
speed = 1.5
scale = 1.2
[[instance]]
character = "man"
position = [0.0, 0.0, 0.0]
clip = "idle"
walk = true
"#
    );
    let s = parse(&text).unwrap();
    let man = &s.characters[0];
    let g = crowd_core::procedural::gait(man, man.clip_index("walk").unwrap()).unwrap();
    assert!((s.instances[0].walk_speed - g.ground_speed).abs() < 1e-6);
    assert!((s.instances[1].walk_speed - g.ground_speed * 1.5 * 1.2).abs() < 1e-5);
    // One cycle moves the walker by its stride length.
    let d = s.instances[0].walk_speed * man.clips[s.instances[0].clip as usize].duration;
    assert!(
        (d - g.stride_length).abs() < 1e-4,
        "{d} vs {}",
        g.stride_length
    );
    assert!(
        s.instances[2].walk_speed.abs() < 0.1 * g.ground_speed,
        "idle barely moves"
    );
}

fn line_of(e: &SceneError) -> Option<usize> {
    e.line
}

#[test]
fn errors_name_the_file_and_line() {
    let cases: [(&str, usize, &str); 8] = [
        ("seed = 1\ncolour = 3\n", 2, "colour"),
        ("[camera]\nposition = [0.0, 1.0, 0.0]\nzoom = 2\n", 3, "zoom"),
        (
            "[[character]]\nname = \"a\"\nfile = \"no/such/file.glb\"\n",
            3,
            "not found",
        ),
        (
            "[[character]]\nname = \"a\"\nprocedural = \"humanoid\"\ndetail = 400\n\n[[instance]]\ncharacter = \"b\"\nposition = [0.0, 0.0, 0.0]\n",
            7,
            "no character named \"b\"",
        ),
        (
            "[[character]]\nname = \"a\"\nprocedural = \"humanoid\"\ndetail = 400\n[[instance]]\ncharacter = \"a\"\nposition = [0.0, 0.0, 0.0]\nclip = \"dance\"\n",
            8,
            "no clip \"dance\"",
        ),
        (
            "[[character]]\nname = \"a\"\nprocedural = \"humanoid\"\ndetail = 400\n[[instance]]\ncharacter = \"a\"\nposition = [0.0, 0.0, 0.0]\nheadng = 3\n",
            8,
            "headng",
        ),
        (
            "[[character]]\nname = \"a\"\nprocedural = \"robot\"\n",
            3,
            "robot",
        ),
        ("[lod]\npolicy = \"best\"\n", 2, "best"),
    ];
    for (text, line, what) in cases {
        let e = parse(text).unwrap_err();
        let msg = e.to_string();
        assert_eq!(line_of(&e), Some(line), "{msg}");
        assert!(msg.contains(what), "{msg}");
        assert!(msg.starts_with(&format!("test.toml:{line}:")), "{msg}");
    }
    let layout =
        format!("{CHARACTERS}\n[[layout]]\nkind = \"grid\"\nrows = 2\ncolumns = 2\nradius = 3.0\n");
    let e = parse(&layout).unwrap_err().to_string();
    assert!(e.contains("takes no radius"), "{e}");
    let layout = format!("{CHARACTERS}\n[[layout]]\nkind = \"spiral\"\ncount = 2\n");
    let e = parse(&layout).unwrap_err().to_string();
    assert!(e.contains("spiral"), "{e}");
    let e = Scene::from_file(Path::new("no/such/scene.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no/such/scene.toml"), "{e}");
}

#[test]
fn the_scene_files_of_the_repository_load() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fixtures/scenes");
    let mut seen = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            // Scenes that use the shared fixtures need them.
            if text.contains("asset =")
                && crowd_core::assets::fixture_for_test("CesiumMan.glb").is_none()
            {
                continue;
            }
            let s = Scene::from_file(&p).unwrap_or_else(|e| panic!("{e}"));
            assert!(!s.instances.is_empty(), "{}", p.display());
            seen += 1;
        }
    }
    assert!(seen >= 2);
}

#[test]
fn the_default_scene_is_a_plaza_crowd_at_eye_height() {
    let s = Scene::default_scene().unwrap();
    assert_eq!(s.instances.len(), DEFAULT_INSTANCES as usize);
    assert!(s.characters.len() >= 3);
    assert!((s.camera.position.y - 1.7).abs() < 1e-6);
    assert_eq!((s.camera.width, s.camera.height), (1280, 720));
    let mut kinds = [0usize; 3];
    let mut clips = std::collections::BTreeSet::new();
    let mut walking = 0;
    for i in &s.instances {
        kinds[i.character as usize] += 1;
        clips.insert(&s.characters[i.character as usize].clips[i.clip as usize].name);
        walking += usize::from(i.walk_speed > 0.1);
        let r = glam::Vec2::new(i.position[0], i.position[2]).length();
        assert!(r <= plaza_radius(DEFAULT_INSTANCES) + 1.0);
    }
    assert!(kinds.iter().all(|&k| k > 1000), "{kinds:?}");
    assert!(clips.len() >= 3, "{clips:?}");
    assert!(
        walking > s.instances.len() / 3,
        "a walking crowd: {walking}"
    );
}

#[test]
fn more_instances_make_the_same_plaza_denser_and_wider() {
    let small = Scene::default_crowd(1_000).unwrap();
    let big = Scene::default_crowd(100_000).unwrap();
    assert_eq!(small.instances.len(), 1_000);
    assert_eq!(big.instances.len(), 100_000);
    let (rs, rb) = (plaza_radius(1_000), plaza_radius(100_000));
    assert!(rb > rs);
    let density = |n: f32, r: f32| n / (std::f32::consts::PI * r * r);
    assert!(density(100_000.0, rb) > density(1_000.0, rs));
    assert_eq!(big.camera, default_camera(100_000));
    assert_eq!(
        Scene::default_crowd(1_000).unwrap().instances,
        small.instances
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn layouts_are_seeded_and_in_bounds(
        seed in any::<u64>(),
        count in 0u32..200,
        radius in 1.0f32..50.0,
        ring in 0u32..40,
        kind in 0usize..4,
    ) {
        let layout = match kind {
            0 => format!("kind = \"plaza\"\nradius = {radius:?}\ncount = {count}\nring = {ring}"),
            1 => format!("kind = \"random\"\nmin = [-{radius:?}, -{radius:?}]\nmax = [{radius:?}, {radius:?}]\ncount = {count}"),
            2 => format!("kind = \"grid\"\nrows = {}\ncolumns = {}\nspacing = 1.5\njitter = 0.3", count % 17, ring % 11),
            _ => format!("kind = \"columns\"\nrows = {}\ncolumns = {}", count % 13, ring % 7),
        };
        let text = format!("seed = {seed}\n{CHARACTERS}\n[[layout]]\n{layout}\nclips = [\"walk\", \"idle\", \"run\"]\nwalk = true\n");
        let a = parse(&text).unwrap();
        let b = parse(&text).unwrap();
        prop_assert_eq!(bytes(&a), bytes(&b));
        for i in &a.instances {
            let c = &a.characters[i.character as usize];
            prop_assert!((i.clip as usize) < c.clips.len());
            prop_assert!(i.position.iter().all(|x| x.is_finite()));
            prop_assert!(i.walk_speed.is_finite() && i.walk_speed >= 0.0);
            if kind <= 1 {
                let r = glam::Vec2::new(i.position[0], i.position[2]).length();
                prop_assert!(r <= (radius + 1.0) * std::f32::consts::SQRT_2);
            }
        }
        if a.instances.len() > 4 && kind <= 1 {
            let other = text.replace(&format!("seed = {seed}"), &format!("seed = {}", seed.wrapping_add(1)));
            let c = parse(&other).unwrap();
            prop_assert_ne!(bytes(&a), bytes(&c));
        }
    }
}
