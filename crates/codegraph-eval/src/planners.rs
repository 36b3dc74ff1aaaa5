//! Which planner each episode runs: the task's reference planner, a file the user names
//! (`eval --planner`), or one synthesized per task instruction from that task's `G_0`
//! (`eval --synth`). Every report and episode log names the planner it ran by file and
//! content hash ([`PlannerName`]), so two tables can only be compared when they name the same
//! planners.

use crate::config::{EpisodeConfig, Method};
use crate::error::{EvalError, Result};
use codegraph_planner::{fingerprint, synthesize, Chat, GraphView, SynthRequest, WorkerCommand};
use codegraph_sim::{TaskKind, TaskSelection};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A planner as reports and logs name it: where it came from and what it is.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlannerName {
    /// The file it was read from (`planners/<file>` for a reference planner), or the cache
    /// file of a synthesized one.
    pub file: String,
    /// FNV-1a 64 of its source (`fnv1a64:<16 hex digits>`), as planner snapshots carry it.
    pub fingerprint: String,
}

impl PlannerName {
    /// The planner `config` runs.
    pub fn of(config: &EpisodeConfig) -> Self {
        if let Some((file, source)) = &config.planner {
            Self {
                file: file.clone(),
                fingerprint: fingerprint(source),
            }
        } else {
            let p = config.task.reference_planner();
            Self {
                file: format!("planners/{}", p.file),
                fingerprint: fingerprint(p.source),
            }
        }
    }
}

impl std::fmt::Display for PlannerName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} ({})", self.file, self.fingerprint)
    }
}

/// One `--planner` choice: the tasks it is for and the planner.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannerOverride {
    /// The task variants it runs for (a family names all of its variants).
    pub tasks: TaskSelection,
    /// The file name reports give it.
    pub file: String,
    /// Its Python source.
    pub source: String,
}

impl PlannerOverride {
    /// Parses one `--planner` value, `FILE` or `TASK=FILE`, and reads the file. A bare `FILE`
    /// needs `selected` to name one task family (the one it is for).
    pub fn parse(value: &str, selected: &[TaskSelection]) -> Result<Self> {
        let (tasks, path) = if let Some((task, path)) = value.split_once('=') {
            let tasks = TaskSelection::parse(task.trim())
                .map_err(|e| EvalError::Invalid(format!("--planner {value}: {e}")))?;
            (tasks, path)
        } else {
            let families: std::collections::BTreeSet<_> =
                selected.iter().flat_map(|s| s.families()).collect();
            let [family] = families.into_iter().collect::<Vec<_>>()[..] else {
                return Err(EvalError::Invalid(format!(
                    "--planner {value}: several task families are selected; say which this planner is for, as --planner TASK={value}"
                )));
            };
            (TaskSelection::Family(family), value)
        };
        let source = read_planner(Path::new(path))?;
        Ok(Self {
            tasks,
            file: path.to_owned(),
            source,
        })
    }

    /// Whether it is for `kind`.
    pub fn covers(&self, kind: TaskKind) -> bool {
        self.tasks.kinds().contains(&kind)
    }
}

/// The largest planner file read (a planner is a few dozen lines; this bounds a mistake).
pub const MAX_PLANNER_BYTES: u64 = 1 << 20;

fn read_planner(path: &Path) -> Result<String> {
    let io = |source| EvalError::Io {
        path: path.display().to_string(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() || meta.len() > MAX_PLANNER_BYTES {
        return Err(EvalError::Invalid(format!(
            "planner {}: not a regular file of at most {MAX_PLANNER_BYTES} bytes",
            path.display()
        )));
    }
    std::fs::read_to_string(path).map_err(io)
}

/// Whether `method` runs planner code (all but the `vlm-loop` baseline).
pub fn runs_a_planner(method: Method) -> bool {
    method != Method::VlmLoop
}

/// Gives each config the planner the last matching override names (later `--planner` values
/// win); the others keep theirs. Errors when an override matches no config to run a planner.
pub fn assign_planners(configs: &mut [EpisodeConfig], overrides: &[PlannerOverride]) -> Result<()> {
    for o in overrides {
        let mut used = false;
        for c in configs.iter_mut() {
            if runs_a_planner(c.method) && o.covers(c.task) {
                c.planner = Some((o.file.clone(), o.source.clone()));
                used = true;
            }
        }
        if !used {
            return Err(EvalError::Invalid(format!(
                "--planner {}: no selected task runs it (tasks: {})",
                o.file,
                o.tasks.name()
            )));
        }
    }
    Ok(())
}

/// How `eval --synth` synthesizes.
#[derive(Clone, Debug)]
pub struct SynthSettings {
    /// Most rounds per planner (the first attempt plus repairs).
    pub max_rounds: usize,
    /// Verification trials with injected failures.
    pub trials: usize,
    /// The planner cache (verified planners by instruction, `G_0` signature and model).
    pub cache_dir: PathBuf,
    /// Candidates run in this sandbox worker (LLM code is untrusted).
    pub worker: Option<WorkerCommand>,
}

/// What `eval --synth` wrote for one task variant.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SynthesizedPlanner {
    /// The variant (one planner per instruction).
    pub task: TaskKind,
    /// The seed whose `G_0` it was written from.
    pub g0_seed: u64,
    /// The planner's name (its cache file and fingerprint).
    pub planner: PlannerName,
    /// Rounds used (0: from the cache).
    pub rounds: usize,
}

/// Synthesizes (verified, repaired, cached) one planner per task instruction among `configs`
/// that runs planner code and has no planner yet, from the `G_0` its first episode sees (same
/// world, perception and confirmation frames), and gives it to every such episode of that
/// variant. `on_start` is told each variant before its synthesis starts (a progress line).
pub fn synthesize_planners(
    configs: &mut [EpisodeConfig],
    chat: &dyn Chat,
    settings: &SynthSettings,
    on_start: &dyn Fn(TaskKind),
) -> Result<Vec<SynthesizedPlanner>> {
    let mut out = Vec::new();
    for kind in TaskKind::ALL {
        let wanting =
            |c: &EpisodeConfig| runs_a_planner(c.method) && c.task == kind && c.planner.is_none();
        let Some(first) = configs.iter().find(|c| wanting(c)).cloned() else {
            continue;
        };
        on_start(kind);
        let g0 = crate::episode::initial_graph_of(&first)?;
        let mut view = GraphView::of(&g0);
        view.seed = first.seed;
        let request = SynthRequest {
            instruction: kind.instruction().to_owned(),
            g0: view,
            task: Some(kind.family()),
            max_rounds: settings.max_rounds,
            trials: settings.trials,
            worker: settings.worker.clone(),
        };
        let outcome = synthesize(chat, &request, Some(&settings.cache_dir))?;
        let file = outcome.cached_at.as_ref().map_or_else(
            || format!("synthesized:{}", kind.name()),
            |p| p.display().to_string(),
        );
        let name = PlannerName {
            file: file.clone(),
            fingerprint: fingerprint(&outcome.source),
        };
        for c in configs.iter_mut().filter(|c| wanting(c)) {
            c.planner = Some((file.clone(), outcome.source.clone()));
        }
        out.push(SynthesizedPlanner {
            task: kind,
            g0_seed: first.seed,
            planner: name,
            rounds: outcome.rounds,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use codegraph_sim::TaskFamily;

    #[test]
    fn a_reference_planner_is_named_by_its_file_and_hash() {
        let c = EpisodeConfig::new(TaskKind::SwapCupsBlueFirst, 0, Method::CodeGraph);
        let name = PlannerName::of(&c);
        assert_eq!(name.file, "planners/swap_cups.py");
        assert_eq!(
            name.fingerprint,
            fingerprint(TaskKind::SwapCupsBlueFirst.reference_planner().source)
        );
    }

    #[test]
    fn overrides_go_to_their_tasks_and_never_to_the_vlm_baseline() {
        let mut configs = vec![
            EpisodeConfig::new(TaskKind::SwapCupsBlackFirst, 0, Method::CodeGraph),
            EpisodeConfig::new(TaskKind::SwapCupsBlueFirst, 1, Method::Markovian),
            EpisodeConfig::new(TaskKind::SwapCupsBlueFirst, 1, Method::VlmLoop),
            EpisodeConfig::new(TaskKind::PlaceAndStack, 0, Method::CodeGraph),
        ];
        let o = PlannerOverride {
            tasks: TaskSelection::Family(TaskFamily::SwapCups),
            file: "mine.py".into(),
            source: "def policy(graph):\n    return ('done', [])\n".into(),
        };
        assign_planners(&mut configs, std::slice::from_ref(&o)).unwrap();
        let files: Vec<_> = configs.iter().map(|c| PlannerName::of(c).file).collect();
        assert_eq!(
            files,
            [
                "mine.py",
                "mine.py",
                "planners/swap_cups.py",
                "planners/place_and_stack.py"
            ]
        );
        let unused = PlannerOverride {
            tasks: TaskSelection::Kind(TaskKind::PickPlaceTwice),
            ..o
        };
        assert!(assign_planners(&mut configs, &[unused]).is_err());
    }

    #[test]
    fn a_bare_planner_file_needs_one_task_family() {
        let dir = std::env::temp_dir().join(format!("cg-planner-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.py");
        std::fs::write(&path, "def policy(graph):\n    return ('done', [])\n").unwrap();
        let p = path.display().to_string();
        let swap = [TaskSelection::Family(TaskFamily::SwapCups)];
        let o = PlannerOverride::parse(&p, &swap).unwrap();
        assert!(o.covers(TaskKind::SwapCupsBlackFirst) && o.covers(TaskKind::SwapCupsBlueFirst));
        let err = PlannerOverride::parse(&p, &[TaskSelection::All]).unwrap_err();
        assert!(err.to_string().contains("TASK="), "{err}");
        let o =
            PlannerOverride::parse(&format!("place-and-stack={p}"), &[TaskSelection::All]).unwrap();
        assert!(o.covers(TaskKind::PlaceAndStack) && !o.covers(TaskKind::PickPlaceTwice));
        let err = PlannerOverride::parse("nope=x.py", &swap).unwrap_err();
        assert!(err.to_string().contains("unknown task"), "{err}");
        assert!(PlannerOverride::parse(&dir.display().to_string(), &swap).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
