//! `elhplan site check`: the committed example site passes; each class of
//! mistake in the semantic file or the map is refused naming its field
//! (and, for the map, the cell).
#![allow(clippy::unwrap_used)]

use elhplan_site::check;
use std::path::{Path, PathBuf};

/// An edit of the semantic file.
type SiteEdit = dyn Fn(&mut serde_json::Value);
/// An edit of the map YAML.
type MapEdit = dyn Fn(String) -> String;

fn example() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../sites/example")
}

/// A copy of the example site in a scratch folder, the semantic file
/// edited by `edit` and the map YAML by `map`.
fn variant(
    tag: &str,
    edit: impl Fn(&mut serde_json::Value),
    map: impl Fn(String) -> String,
) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("elhplan-site-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(example().join("map.pgm"), dir.join("map.pgm")).unwrap();
    let yaml = std::fs::read_to_string(example().join("map.yaml")).unwrap();
    std::fs::write(dir.join("map.yaml"), map(yaml)).unwrap();
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(example().join("site.json")).unwrap())
            .unwrap();
    edit(&mut v);
    let path = dir.join("site.json");
    std::fs::write(&path, v.to_string()).unwrap();
    path
}

fn refused(path: &Path) -> String {
    match check(path) {
        Ok(_) => panic!("{} was accepted", path.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn the_example_site_is_sound() {
    let site = check(&example().join("site.json")).unwrap();
    let text = site.describe();
    assert!(text.contains("160 x 100 cells at 0.05 m"), "{text}");
    assert!(
        text.contains("2 rooms, 1 doors, 3 furniture, 2 objects, 2 robots: ok"),
        "{text}"
    );
}

#[test]
fn mistakes_in_the_semantic_file_name_their_field() {
    let same = |y: String| y;
    let cases: Vec<(&str, Box<SiteEdit>, &str)> = vec![
        (
            "unknown-field",
            Box::new(|v| v["colour"] = "red".into()),
            "unknown field `colour`",
        ),
        (
            "bad-kind",
            Box::new(|v| v["rooms"][1]["kind"] = "garage".into()),
            "`rooms[1].kind`: unknown room kind `garage`",
        ),
        (
            "two-rects",
            Box::new(|v| {
                v["rooms"][0]["rects"] =
                    serde_json::json!([[0.1, 0.1, 2.0, 4.9], [2.0, 0.1, 3.95, 4.9]])
            }),
            "`rooms[0].rects`: 2 rectangles",
        ),
        (
            "door-in-wall",
            Box::new(|v| v["doors"][0]["y"] = 1.0.into()),
            "`doors[0]`: the doorway is not free (cell (80, 20) is occupied)",
        ),
        (
            "unknown-class",
            Box::new(|v| v["objects"][0]["class"] = "spaceship".into()),
            "`objects[0].class`: unknown class `spaceship`",
        ),
        (
            "furniture-as-object",
            Box::new(|v| v["objects"][1]["class"] = "sofa".into()),
            "`objects[1].class`: `sofa` is furniture",
        ),
        (
            "object-in-wall",
            Box::new(|v| v["objects"][1]["y"] = 0.05.into()),
            "`objects[1]`",
        ),
        (
            "robot-outside",
            Box::new(|v| v["robots"][1]["x"] = 20.0.into()),
            "`robots[1]`: the start is not free (outside the map)",
        ),
        (
            "robots-close",
            Box::new(|v| v["robots"][1]["y"] = 1.2.into()),
            "`robots[1]` starts within 0.5 m of `robots[0]`",
        ),
        (
            "no-door",
            Box::new(|v| v["doors"] = serde_json::json!([])),
            "`rooms[1]`: no door path from robot 0's room 0",
        ),
        (
            "on-missing",
            Box::new(|v| v["objects"][0]["on"] = "shelf-9".into()),
            "`objects[0].on`: no furniture `shelf-9`",
        ),
    ];
    for (tag, edit, want) in cases {
        let text = refused(&variant(tag, edit, same));
        assert!(text.contains(want), "{tag}: {text}");
    }
}

#[test]
fn mistakes_in_the_map_name_their_key() {
    let keep = |_: &mut serde_json::Value| {};
    let cases: Vec<(&str, Box<MapEdit>, &str)> = vec![
        (
            "no-res",
            Box::new(|y| y.replace("resolution: 0.05\n", "")),
            "`resolution` is missing",
        ),
        (
            "bad-res",
            Box::new(|y| y.replace("resolution: 0.05", "resolution: fast")),
            "`resolution`: `fast` is not a finite number",
        ),
        (
            "yaw",
            Box::new(|y| y.replace("[0.0, 0.0, 0.0]", "[0.0, 0.0, 0.5]")),
            "`origin`: yaw 0.5 is not supported",
        ),
        (
            "thresh",
            Box::new(|y| y.replace("free_thresh: 0.196", "free_thresh: 0.9")),
            "want 0 <= free < occupied <= 1",
        ),
        (
            "no-image",
            Box::new(|y| y.replace("map.pgm", "absent.pgm")),
            "image ",
        ),
        (
            "mode",
            Box::new(|y| y.replace("trinary", "scale")),
            "`mode`: `scale` is not supported",
        ),
    ];
    for (tag, edit, want) in cases {
        let text = refused(&variant(tag, keep, edit));
        assert!(text.contains(want), "{tag}: {text}");
    }
    // a truncated image names what is missing
    let path = variant("cut-pgm", keep, |y| y);
    let pgm = path.with_file_name("map.pgm");
    let bytes = std::fs::read(&pgm).unwrap();
    std::fs::write(&pgm, &bytes[..bytes.len() / 2]).unwrap();
    let text = refused(&path);
    assert!(
        text.contains("bytes of pixels, 160 x 100 needs 16000"),
        "{text}"
    );
}
