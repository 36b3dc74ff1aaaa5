//! `sim record` -> `relabel` (single process and sharded) -> `relabel merge`, end to end through
//! the binary: LeRobot datasets of both versions, read back by our reader, by pyarrow
//! (`tools/lerobot_check.py`) and with ffmpeg, every frame's task and mask checked.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use codegraph_core::Subtask;
use codegraph_lerobot::{image_frames, Column, Dataset, Ffmpeg};
use codegraph_test_support::{ffmpeg_av1, repo, skip_or_fail, TempDir};
use std::path::{Path, PathBuf};
use std::process::Command;

fn codegraph(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("run codegraph")
}

fn ok(args: &[&str]) -> String {
    let out = codegraph(args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "codegraph {args:?} failed:\n{stderr}");
    stderr
}

fn files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).unwrap().to_owned());
            }
        }
    }
    out.sort();
    out
}

fn assert_same_tree(a: &Path, b: &Path) {
    let (fa, fb) = (files(a), files(b));
    assert_eq!(
        fa,
        fb,
        "{} and {} hold different files",
        a.display(),
        b.display()
    );
    for f in &fa {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{} differs",
            f.display()
        );
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Checks every frame of `relabelled` against the ground truth of `recorded`: its task is a
/// subtask of the executor grammar, its instruction the original; masked pixels lie on objects
/// or the robot; the object the subtask picks is shown, with at most the plate it stands on, and
/// the other plates are hidden.
fn check_frames(recorded: &Dataset, relabelled: &Dataset, ffmpeg: &Ffmpeg) -> usize {
    let mut checked = 0;
    for (src, ep) in recorded.episodes.iter().zip(&relabelled.episodes) {
        let input = recorded.read_frames(src).unwrap();
        let output = relabelled.read_frames(ep).unwrap();
        let tasks = relabelled.frame_tasks(&output).unwrap();
        let Some(Column::Str(instructions)) = output.get("instruction") else {
            panic!("no instruction column")
        };
        assert_eq!(instructions, &recorded.frame_tasks(&input).unwrap());
        let Some(Column::Str(objects)) = input.get("observation.ids.objects") else {
            panic!("no objects")
        };
        let objects: serde_json::Value = serde_json::from_str(&objects[0]).unwrap();
        let find = |label: &str, colour: &str| {
            objects["objects"]
                .as_array()
                .unwrap()
                .iter()
                .find(|o| o["label"] == label && o["color"] == colour)
                .map(|o| o["id"].as_u64().unwrap() as u32)
        };
        let red_cube = find("cube", "red").expect("a red cube");
        let plates: Vec<u32> = objects["objects"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|o| o["label"] == "plate")
            .map(|o| o["id"].as_u64().unwrap() as u32)
            .collect();
        let ids_all = image_frames(input.get("observation.ids.shoulder").unwrap()).unwrap();
        let masked = relabelled
            .read_video(ffmpeg, ep, "observation.images.shoulder")
            .unwrap();
        for (i, task) in tasks.iter().enumerate() {
            Subtask::parse(task)
                .unwrap_or_else(|e| panic!("frame {i}: task {task:?} is not a subtask: {e}"));
            let ids = codegraph_relabel::ids_of_rgb(&ids_all[i].2);
            let (w, h) = (ids_all[i].0, ids_all[i].1);
            let near_something = |x: usize, y: usize| {
                (y.saturating_sub(3)..(y + 4).min(h))
                    .any(|yy| (x.saturating_sub(3)..(x + 4).min(w)).any(|xx| ids[yy * w + xx] != 0))
            };
            let (mut bright, mut stray) = (0usize, 0usize);
            let (mut cube_px, mut cube_shown) = (0usize, 0usize);
            // Per plate: (pixels, lit pixels).
            let mut plate_px: std::collections::BTreeMap<u32, (usize, usize)> =
                std::collections::BTreeMap::new();
            for y in 0..h {
                for x in 0..w {
                    let p = &masked[i][(y * w + x) * 3..(y * w + x) * 3 + 3];
                    let lit = p.iter().any(|&c| c > 60);
                    if lit {
                        bright += 1;
                        if !near_something(x, y) {
                            stray += 1;
                        }
                    }
                    if plates.contains(&ids[y * w + x]) {
                        let e = plate_px.entry(ids[y * w + x]).or_default();
                        e.0 += 1;
                        e.1 += usize::from(lit);
                    }
                    if ids[y * w + x] == red_cube {
                        cube_px += 1;
                        cube_shown += usize::from(lit);
                    }
                }
            }
            assert!(
                stray * 100 <= bright.max(100),
                "episode {} frame {i}: {stray} of {bright} lit pixels lie off every object",
                ep.index
            );
            if task == "pick up the red cube" {
                // Picking shows the cube and what it stands on: one plate at most, the others
                // blacked out (AV1 bleeds at edges).
                let shown: Vec<_> = plate_px
                    .iter()
                    .filter(|(_, &(px, lit))| px >= 200 && lit * 10 > px)
                    .collect();
                assert!(shown.len() <= 1, "episode {} frame {i}: plates shown (id, pixels, lit) {shown:?} while the task picks the cube", ep.index);
            }
            if task == "pick up the red cube" && cube_px >= 40 {
                assert!(cube_shown * 2 >= cube_px, "episode {} frame {i}: the red cube is masked out ({cube_shown}/{cube_px}) while the task picks it", ep.index);
            }
            checked += 1;
        }
    }
    checked
}

fn python_with_pyarrow() -> Option<String> {
    let python = std::env::var("CODEGRAPH_PYTHON").unwrap_or_else(|_| "python3".into());
    let has = Command::new(&python)
        .args(["-c", "import pyarrow"])
        .output()
        .is_ok_and(|o| o.status.success());
    if has {
        Some(python)
    } else {
        skip_or_fail(&format!(
            "{python} has no pyarrow (CODEGRAPH_PYTHON; pip install -r bench/requirements.txt)"
        ))
    }
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d and a Python with pyarrow (.ci/run installs both)"]
fn recorded_demonstrations_relabel_into_masked_subtask_data_and_shards_merge_identically() {
    let Some(()) = ffmpeg_av1() else { return };
    let Some(python) = python_with_pyarrow() else {
        return;
    };
    let ffmpeg = Ffmpeg::detect().unwrap();
    for format in ["lerobot-v2.1", "lerobot-v3.0"] {
        let tmp = TempDir::new("dataset");
        let (rec, single, merged) = (tmp.join("recorded"), tmp.join("single"), tmp.join("merged"));
        let said = ok(&[
            "sim",
            "record",
            "--task",
            "pick-place-twice",
            "--episodes",
            "3",
            "--seed",
            "3",
            "--ideal",
            "--with-ids",
            "--format",
            format,
            "--out",
            s(&rec),
        ]);
        assert!(said.contains("recorded 3 episodes"), "{said}");
        let relabel = |out: &Path, extra: &[&str]| {
            let mut args = vec![
                "relabel",
                "--dataset",
                s(&rec),
                "--out",
                s(out),
                "--segmentation-key",
                "observation.ids",
            ];
            args.extend_from_slice(extra);
            ok(&args)
        };
        relabel(&single, &[]);
        // Without --segmentation-key, relabel finds the ids the dataset carries and says so.
        let found = tmp.join("found");
        let said = ok(&["relabel", "--dataset", s(&rec), "--out", s(&found)]);
        assert!(
            said.contains("--segmentation-key observation.ids"),
            "{said}"
        );
        assert_same_tree(&single, &found);
        let shards: Vec<PathBuf> = (0..2).map(|i| tmp.join(&format!("shard{i}"))).collect();
        for (i, shard) in shards.iter().enumerate() {
            relabel(
                shard,
                &["--shard-index", &i.to_string(), "--num-shards", "2"],
            );
        }
        let mut args = vec!["relabel", "merge", s(&merged)];
        args.extend(shards.iter().map(|p| s(p)));
        ok(&args);
        assert_same_tree(&single, &merged);

        let recorded = Dataset::open(&rec).unwrap();
        let relabelled = Dataset::open(&single).unwrap();
        assert_eq!(
            relabelled.info.version.as_str(),
            &format["lerobot-".len()..]
        );
        assert!(relabelled.tasks.len() >= 3, "{:?}", relabelled.tasks);
        assert!(
            relabelled.tasks.iter().all(|t| !t.contains(", then")),
            "{:?}",
            relabelled.tasks
        );
        let frames = check_frames(&recorded, &relabelled, &ffmpeg);
        assert_eq!(frames as u64, relabelled.info.total_frames);

        // pyarrow reads every frame's task as our reader does.
        let mut expected = Vec::new();
        for ep in &relabelled.episodes {
            expected.extend(
                relabelled
                    .frame_tasks(&relabelled.read_frames(ep).unwrap())
                    .unwrap(),
            );
        }
        let expect = tmp.join("expect.json");
        std::fs::write(&expect, serde_json::to_string(&expected).unwrap()).unwrap();
        for dir in [&rec, &single] {
            let mut cmd = Command::new(&python);
            cmd.arg(repo().join("tools/lerobot_check.py")).arg(dir);
            if dir == &single {
                cmd.arg("--expect-tasks").arg(&expect);
            }
            let out = cmd.output().unwrap();
            assert!(
                out.status.success(),
                "lerobot_check {}: {}",
                dir.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }

        // A rerun resumes: nothing rewritten; a lost episode is redone identically.
        let said = relabel(&single, &[]);
        assert!(
            said.contains("relabelled 0 episodes (3 already done)"),
            "{said}"
        );
        std::fs::remove_file(single.join(".codegraph/episodes/episode_000002.json")).unwrap();
        let said = relabel(&single, &[]);
        assert!(
            said.contains("relabelled 1 episodes (2 already done)"),
            "{said}"
        );
        assert_same_tree(&single, &merged);
    }
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d (.ci/run installs it)"]
fn relabel_of_some_cameras_finishes_and_keeps_the_others_as_recorded() {
    let Some(()) = ffmpeg_av1() else { return };
    let ffmpeg = Ffmpeg::detect().unwrap();
    let tmp = TempDir::new("dataset-cameras");
    let (rec, out) = (tmp.join("rec"), tmp.join("out"));
    ok(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "1",
        "--ideal",
        "--with-ids",
        "--out",
        s(&rec),
    ]);
    let planner = repo().join("planners/pick_place_twice.py");
    // It used to hang at 0 % CPU (the left-out camera's encoder never got a frame): give it a
    // generous deadline and fail rather than hang the suite.
    let mut child = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args([
            "relabel",
            "--dataset",
            s(&rec),
            "--out",
            s(&out),
            "--planner",
            s(&planner),
            "--segmentation-key",
            "observation.ids",
            "--cameras",
            "observation.images.shoulder",
        ])
        .env("RUST_LOG", "warn")
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_mins(5);
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("relabel --cameras with a camera left out did not finish");
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    assert!(status.success());
    let (recorded, relabelled) = (Dataset::open(&rec).unwrap(), Dataset::open(&out).unwrap());
    let episode = &recorded.episodes[0];
    let key = "observation.images.wrist";
    let (before, after) = (
        recorded.read_video(&ffmpeg, episode, key).unwrap(),
        relabelled
            .read_video(&ffmpeg, &relabelled.episodes[0], key)
            .unwrap(),
    );
    assert_eq!(before.len(), after.len());
    // Not masked: the same frames, up to the video codec's loss.
    for (a, b) in before.iter().zip(&after) {
        let diff: u64 = a
            .iter()
            .zip(b)
            .map(|(x, y)| u64::from(x.abs_diff(*y)))
            .sum();
        let mean = diff as f64 / a.len() as f64;
        assert!(mean < 8.0, "the wrist view changed by {mean:.1} per byte");
    }
    // A rerun resumes only the same run: other settings are refused, naming what differs,
    // until --force starts over.
    let rerun = |extra: &[&str]| {
        let mut args = vec![
            "relabel",
            "--dataset",
            s(&rec),
            "--out",
            s(&out),
            "--planner",
            s(&planner),
            "--segmentation-key",
            "observation.ids",
            "--cameras",
            "observation.images.shoulder",
        ];
        args.extend_from_slice(extra);
        codegraph(&args)
    };
    let same = rerun(&[]);
    assert!(same.status.success());
    assert!(String::from_utf8_lossy(&same.stderr).contains("(1 already done)"));
    let other = rerun(&["--horizon", "5"]);
    let said = String::from_utf8_lossy(&other.stderr);
    assert_eq!(other.status.code(), Some(1), "{said}");
    assert!(
        said.contains("another run") && said.contains("horizon"),
        "{said}"
    );
    let forced = rerun(&["--horizon", "5", "--force"]);
    let said = String::from_utf8_lossy(&forced.stderr);
    assert!(forced.status.success(), "{said}");
    assert!(said.contains("(0 already done)"), "{said}");
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d (.ci/run installs it)"]
fn merge_takes_only_the_complete_shards_of_one_run_in_order() {
    let Some(()) = ffmpeg_av1() else { return };
    let tmp = TempDir::new("dataset-merge");
    let rec = tmp.join("rec");
    ok(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "2",
        "--ideal",
        "--with-ids",
        "--out",
        s(&rec),
    ]);
    let planner = repo().join("planners/pick_place_twice.py");
    let shard = |index: &str, extra: &[&str]| {
        let out = tmp.join(&format!("shard{index}{}", extra.join("")));
        let mut args = vec![
            "relabel",
            "--dataset",
            s(&rec),
            "--out",
            s(&out),
            "--planner",
            s(&planner),
            "--segmentation-key",
            "observation.ids",
            "--num-shards",
            "2",
            "--shard-index",
            index,
        ];
        args.extend_from_slice(extra);
        ok(&args);
        out
    };
    let (s0, s1, s1_other) = (
        shard("0", &[]),
        shard("1", &[]),
        shard("1", &["--horizon", "5"]),
    );
    let merge = |name: &str, shards: &[&PathBuf]| {
        let out = tmp.join(name);
        let mut args = vec!["relabel", "merge", s(&out)];
        args.extend(shards.iter().map(|p| s(p)));
        codegraph(&args)
    };
    for (name, shards, says) in [
        ("reversed", vec![&s1, &s0], "is shard [1,2]"),
        ("twice", vec![&s0, &s0], "is shard [0,2]"),
        ("missing", vec![&s0], "merge takes shards 0..1"),
        ("mixed", vec![&s0, &s1_other], "horizon was 10, now 5"),
    ] {
        let out = merge(name, &shards);
        let said = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {said}");
        assert!(said.contains(says), "{name}: {said}");
        assert!(!tmp.join(name).exists(), "{name}: nothing written");
    }
    let out = merge("merged", &[&s0, &s1]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d (.ci/run installs it)"]
fn relabel_refuses_bad_input_in_one_line_naming_it() {
    let Some(()) = ffmpeg_av1() else { return };
    let tmp = TempDir::new("dataset-errors");
    let rec = tmp.join("rec");
    ok(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "1",
        "--ideal",
        "--out",
        s(&rec),
    ]);
    let fail = |args: &[&str]| {
        let out = codegraph(args);
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let out = tmp.join("out");
    let e = fail(&[
        "relabel",
        "--dataset",
        s(&rec),
        "--out",
        s(&out),
        "--segmentation-key",
        "observation.ids",
    ]);
    assert!(
        e.contains("observation.ids.shoulder") && e.contains("observation.images.shoulder"),
        "{e}"
    );
    let e = fail(&[
        "relabel",
        "--dataset",
        s(&rec),
        "--out",
        s(&rec.join("inside")),
        "--segmentation-key",
        "observation.ids",
    ]);
    assert!(e.contains("never modified"), "{e}");
    let e = fail(&["relabel", "--dataset", s(&rec), "--out", s(&out)]);
    assert!(
        e.contains("--segmentation-key") && e.contains("--seg-model"),
        "{e}"
    );
    // An unsupported codebase version, and an unsupported codec.
    let copy = tmp.join("old");
    std::fs::create_dir_all(copy.join("meta")).unwrap();
    let info = std::fs::read_to_string(rec.join("meta/info.json")).unwrap();
    std::fs::write(
        copy.join("meta/info.json"),
        info.replace("\"v2.1\"", "\"v2.0\""),
    )
    .unwrap();
    let e = fail(&[
        "relabel",
        "--dataset",
        s(&copy),
        "--out",
        s(&out),
        "--segmentation-key",
        "x",
    ]);
    assert!(
        e.contains("unsupported LeRobot codebase version \"v2.0\""),
        "{e}"
    );
    std::fs::write(
        copy.join("meta/info.json"),
        info.replace("\"av1\"", "\"h264\""),
    )
    .unwrap();
    let e = fail(&[
        "relabel",
        "--dataset",
        s(&copy),
        "--out",
        s(&out),
        "--segmentation-key",
        "x",
    ]);
    assert!(e.contains("codec \"h264\""), "{e}");
    assert_eq!(e.trim().lines().count(), 1, "{e}");
    let e = fail(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "1",
        "--format",
        "lerobot-v1.6",
        "--out",
        s(&tmp.join("x")),
    ]);
    assert!(e.contains("v1.6"), "{e}");
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d (.ci/run installs it)"]
fn an_interrupted_relabel_stops_between_frames_and_leaves_no_ffmpeg_running() {
    let Some(()) = ffmpeg_av1() else { return };
    let tmp = TempDir::new("dataset-sigint");
    let (rec, out) = (tmp.join("rec"), tmp.join("out"));
    ok(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "3",
        "--ideal",
        "--with-ids",
        "--out",
        s(&rec),
    ]);
    let planner = repo().join("planners/pick_place_twice.py");
    let child = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args([
            "relabel",
            "--dataset",
            s(&rec),
            "--out",
            s(&out),
            "--planner",
        ])
        .arg(&planner)
        .args(["--segmentation-key", "observation.ids"])
        .env("RUST_LOG", "warn")
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Interrupt once the first episode's videos are being encoded.
    let encoding = out.join("videos/chunk-000/observation.images.shoulder");
    let deadline = std::time::Instant::now() + std::time::Duration::from_mins(1);
    while std::fs::read_dir(&encoding).map_or(true, |d| d.count() == 0) {
        assert!(
            std::time::Instant::now() < deadline,
            "relabel never started encoding"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let killed = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let output = child.wait_with_output().unwrap();
    let said = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{said}");
    assert!(said.contains("interrupted at episode"), "{said}");
    // No encoder outlives it (they would be writing under `out`).
    let left = Command::new("pgrep")
        .args(["-f", s(&out)])
        .output()
        .unwrap();
    assert!(
        left.stdout.is_empty(),
        "still running: {}",
        String::from_utf8_lossy(&left.stdout)
    );
}

fn copy_tree(from: &Path, to: &Path) {
    for f in files(from) {
        let dst = to.join(&f);
        std::fs::create_dir_all(dst.parent().unwrap()).unwrap();
        std::fs::copy(from.join(&f), dst).unwrap();
    }
}

#[test]
#[ignore = "needs ffmpeg with libsvtav1/libdav1d (.ci/run installs it)"]
fn relabel_refuses_metadata_that_disagrees_with_the_data() {
    let Some(()) = ffmpeg_av1() else { return };
    let tmp = TempDir::new("dataset-metadata");
    let rec = tmp.join("rec");
    ok(&[
        "sim",
        "record",
        "--task",
        "pick-place-twice",
        "--episodes",
        "2",
        "--ideal",
        "--with-ids",
        "--out",
        s(&rec),
    ]);
    let planner = repo().join("planners/pick_place_twice.py");
    let relabel = |dataset: &Path| {
        let out = codegraph(&[
            "relabel",
            "--dataset",
            s(dataset),
            "--out",
            s(&dataset.with_extension("out")),
            "--planner",
            s(&planner),
            "--segmentation-key",
            "observation.ids",
        ]);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{} was accepted",
            dataset.display()
        );
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let tampered = |name: &str, edit: &dyn Fn(&Path)| {
        let copy = tmp.join(name);
        copy_tree(&rec, &copy);
        edit(&copy);
        relabel(&copy)
    };
    // One episode listed twice (and so another not at all).
    let e = tampered("twice", &|d| {
        let path = d.join("meta/episodes.jsonl");
        let text = std::fs::read_to_string(&path).unwrap();
        let first = text.lines().next().unwrap().to_owned();
        std::fs::write(&path, format!("{first}\n{first}\n")).unwrap();
    });
    assert!(e.contains("episode 0 is listed twice"), "{e}");
    // A state shape that is not the data's.
    let e = tampered("shape", &|d| {
        let path = d.join("meta/info.json");
        let mut info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        info["features"]["observation.state"]["shape"] = serde_json::json!([7]);
        std::fs::write(&path, info.to_string()).unwrap();
    });
    assert!(
        e.contains("observation.state has 8 values per frame"),
        "{e}"
    );
    // A video of another size than its metadata says: refused, not rescaled.
    let e = tampered("size", &|d| {
        let video = d.join("videos/chunk-000/observation.images.shoulder/episode_000000.mp4");
        let small = d.join("small.mp4");
        let status = Command::new("ffmpeg")
            .args(["-hide_banner", "-loglevel", "error", "-i"])
            .arg(&video)
            .args(["-vf", "scale=160:120", "-c:v", "libsvtav1", "-preset", "12"])
            .arg(&small)
            .status()
            .unwrap();
        assert!(status.success());
        std::fs::rename(&small, &video).unwrap();
    });
    assert!(e.contains("are not 320x240"), "{e}");
    // An fps that is not the videos'.
    let e = tampered("fps", &|d| {
        let path = d.join("meta/info.json");
        let mut info: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        info["fps"] = serde_json::json!(20);
        std::fs::write(&path, info.to_string()).unwrap();
    });
    assert!(e.contains("runs at 10 fps, meta/info.json says 20"), "{e}");
}

#[test]
#[ignore = "needs Ray (CODEGRAPH_RAY_PYTHON, a Python with tools/requirements-ray.txt) and ffmpeg; .ci/run installs both"]
fn the_ray_driver_fans_shards_out_and_equals_the_single_run() {
    let Some(()) = ffmpeg_av1() else { return };
    let Some(python) = std::env::var("CODEGRAPH_RAY_PYTHON")
        .ok()
        .or_else(|| skip_or_fail("CODEGRAPH_RAY_PYTHON is unset"))
    else {
        return;
    };
    let tmp = TempDir::new("dataset-ray");
    let (rec, single, ray_out) = (tmp.join("rec"), tmp.join("single"), tmp.join("ray"));
    ok(&[
        "sim",
        "record",
        "--task",
        "swap-cups",
        "--episodes",
        "2",
        "--ideal",
        "--with-ids",
        "--out",
        s(&rec),
    ]);
    ok(&[
        "relabel",
        "--dataset",
        s(&rec),
        "--out",
        s(&single),
        "--segmentation-key",
        "observation.ids",
    ]);
    let out = Command::new(python)
        .arg(repo().join("tools/ray_relabel.py"))
        .args([
            "--dataset",
            s(&rec),
            "--out",
            s(&ray_out),
            "--num-shards",
            "2",
            "--num-cpus",
            "2",
        ])
        .args([
            "--codegraph",
            env!("CARGO_BIN_EXE_codegraph"),
            "--",
            "--segmentation-key",
            "observation.ids",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "ray driver: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_same_tree(&single, &ray_out);
}

/// The real lerobot's `LeRobotDataset` (`tools/lerobot_read.py`) over a dataset: every frame's
/// task and openpi-style prompt.
fn lerobot_read(python: &str, dir: &Path) -> serde_json::Value {
    let out = Command::new(python)
        .arg(repo().join("tools/lerobot_read.py"))
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "lerobot_read {}: {}",
        dir.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
#[ignore = "needs the real lerobot (CODEGRAPH_LEROBOT_PYTHON: lerobot 0.3.3 for v2.1, CODEGRAPH_LEROBOT3_PYTHON: lerobot 0.4 for v3.0) and ffmpeg; .ci/run installs them"]
fn the_real_lerobot_reads_recorded_and_relabelled_datasets_as_openpi_would() {
    let Some(()) = ffmpeg_av1() else { return };
    for (env, format) in [
        ("CODEGRAPH_LEROBOT_PYTHON", "lerobot-v2.1"),
        ("CODEGRAPH_LEROBOT3_PYTHON", "lerobot-v3.0"),
    ] {
        let Some(python) = std::env::var(env)
            .ok()
            .or_else(|| skip_or_fail(&format!("{env} is unset")))
        else {
            continue;
        };
        let tmp = TempDir::new("dataset-lerobot");
        let (rec, out) = (tmp.join("rec"), tmp.join("out"));
        ok(&[
            "sim",
            "record",
            "--task",
            "place-and-stack",
            "--episodes",
            "2",
            "--ideal",
            "--with-ids",
            "--format",
            format,
            "--out",
            s(&rec),
        ]);
        ok(&[
            "relabel",
            "--dataset",
            s(&rec),
            "--out",
            s(&out),
            "--segmentation-key",
            "observation.ids",
        ]);
        for dir in [&rec, &out] {
            let ours = Dataset::open(dir).unwrap();
            let mut tasks = Vec::new();
            for ep in &ours.episodes {
                tasks.extend(ours.frame_tasks(&ours.read_frames(ep).unwrap()).unwrap());
            }
            let theirs = lerobot_read(&python, dir);
            assert_eq!(theirs["version"], ours.info.version.as_str(), "{format}");
            assert_eq!(theirs["frames"], ours.info.total_frames, "{format}");
            assert_eq!(theirs["episodes"], ours.info.total_episodes, "{format}");
            assert_eq!(
                theirs["tasks"],
                serde_json::json!(tasks),
                "{format} {}",
                dir.display()
            );
            assert_eq!(
                theirs["prompts"],
                serde_json::json!(tasks),
                "{format} {}",
                dir.display()
            );
            assert_eq!(
                theirs["image_shapes"]["observation.images.shoulder"],
                serde_json::json!([3, 240, 320])
            );
        }
    }
}

#[test]
#[ignore = "needs ../shared (lerobot fixtures, YOLOv5s-seg), ONNX Runtime (ORT_DYLIB_PATH) and ffmpeg; .ci/run installs them"]
fn the_fixtures_the_real_lerobot_wrote_relabel_with_the_onnx_segmenter_in_their_own_version() {
    let Some(()) = ffmpeg_av1() else { return };
    let Some(_) = codegraph_test_support::onnx_runtime() else {
        return;
    };
    let Some(model) = codegraph_test_support::shared_file("models/yolov5s-seg-dyn.onnx") else {
        return;
    };
    let Some(labels) = codegraph_test_support::shared_file("models/yolov5s-seg-dyn.names.json")
    else {
        return;
    };
    let ffmpeg = Ffmpeg::detect().unwrap();
    let tmp = TempDir::new("dataset-fixtures");
    // The fixtures' frames are random pixels: nothing is detected, the planner falls back.
    let planner = tmp.write(
        "planner.py",
        "def policy(graph):\n    cups = graph.find('cup')\n    if cups:\n        return ('pick up the ' + cups[0].name, [cups[0].id])\n    return ('pick up the red cube', [])\n",
    );
    for version in ["v2.1", "v3.0"] {
        let Some(input) =
            codegraph_test_support::shared_dir(&format!("fixtures/lerobot/{version}"))
        else {
            return;
        };
        let out = tmp.join(&format!("out-{version}"));
        ok(&[
            "relabel",
            "--dataset",
            s(&input),
            "--out",
            s(&out),
            "--seg-model",
            s(&model),
            "--seg-labels",
            s(&labels),
            "--planner",
            s(&planner),
        ]);
        let (src, dst) = (Dataset::open(&input).unwrap(), Dataset::open(&out).unwrap());
        assert_eq!(dst.info.version.as_str(), version);
        assert_eq!(dst.info.total_frames, 9);
        for (a, b) in src.episodes.iter().zip(&dst.episodes) {
            let (fa, fb) = (src.read_frames(a).unwrap(), dst.read_frames(b).unwrap());
            assert_eq!(fa.get("observation.state"), fb.get("observation.state"));
            assert_eq!(
                fa.get("observation.images.wrist"),
                fb.get("observation.images.wrist")
            );
            assert_eq!(
                fb.get("instruction"),
                Some(&Column::Str(src.frame_tasks(&fa).unwrap()))
            );
            assert!(dst
                .frame_tasks(&fb)
                .unwrap()
                .iter()
                .all(|t| t == "pick up the red cube"));
            // No relevant object: every masked frame is black.
            for frame in dst
                .read_video(&ffmpeg, b, "observation.images.front")
                .unwrap()
            {
                assert!(
                    frame.iter().all(|&v| v < 32),
                    "{version}: a masked frame shows pixels"
                );
            }
        }
    }
}
