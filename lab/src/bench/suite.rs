//! Bench suites: the DCC test set, MovingAI maps with their scenario files, freshly
//! generated random instances (the thesis's test protocol, §2.5.2) and the POGEMA
//! benchmark's own MAPF instances (Skrynnik et al., "POGEMA: A Benchmark Platform for
//! Cooperative Multi-Agent Pathfinding", ICLR 2025; 128 steps); each turns the sweep's flags
//! into a list of instances and loads an instance's map and agents.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use panofleet_engine::limits;
use panofleet_engine::map::{
    AgentPlacement, MapError, Origin, ScenEntry, TestSetInstance, generate_instance, read_map,
    read_scen, testset_paths,
};
use panofleet_engine::prelude::{GridMap, Instance};
use panofleet_engine::rng::stream;

use super::BenchError;

/// The thesis's episode length limit (§2.5.2), ticks.
pub const THESIS_MAX_STEPS: u32 = 256;

/// POGEMA's MAPF episode length (`max_episode_steps` of its benchmark configs), ticks.
pub const POGEMA_MAX_STEPS: u32 = 128;

/// Where a sweep's instances come from.
#[derive(Clone, Debug, PartialEq)]
pub enum Suite {
    /// The DCC test set: `<dir>/<S>x<S>-<N>a/<S>x<S>-<N>a-<k>.map/.scen`.
    DccTestSet {
        /// The test-set folder (holding `40x40-16a/` and the like).
        dir: PathBuf,
        /// Map sides.
        sizes: Vec<u32>,
    },
    /// MovingAI maps with their `.scen` files; the first N lines give N agents.
    MovingAi {
        /// `.map` files.
        maps: Vec<PathBuf>,
        /// `.scen` files, each paired with the map its lines name; empty: every
        /// `<map>-random-<k>.scen` beside each map.
        scens: Vec<PathBuf>,
    },
    /// Random maps of `density` obstacles with agents placed as the DCC generator does, one
    /// stream per (size, density, agents, instance) under the sweep seed.
    Random {
        /// Map sides.
        sizes: Vec<u32>,
        /// Probability that a cell is blocked.
        density: f64,
    },
    /// The POGEMA benchmark's MAPF sets: `<dir>/<set>/instances/<map>.map` with
    /// `<map>-random-0.scen` (the first N lines give N agents); instance k = the k-th map of
    /// the set in name order (its `seed-k`), map label `pogema-<set>`, 128 steps.
    Pogema {
        /// The folder holding `random/` and `mazes/`.
        dir: PathBuf,
        /// The sets (`random`, `mazes`).
        sets: Vec<String>,
    },
}

impl Suite {
    /// The suite's name on the command line and in `sweep.json`.
    pub fn name(&self) -> &'static str {
        match self {
            Suite::DccTestSet { .. } => "dcc-testset",
            Suite::MovingAi { .. } => "movingai",
            Suite::Random { .. } => "random",
            Suite::Pogema { .. } => "pogema",
        }
    }

    /// The agent counts used when `--agents` is not given.
    pub fn default_agents(&self) -> Vec<usize> {
        match self {
            Suite::DccTestSet { .. } => vec![4, 8, 16, 32, 64],
            Suite::MovingAi { .. } => vec![100, 200, 400],
            Suite::Random { .. } => vec![4, 8, 16, 32],
            Suite::Pogema { .. } => vec![8, 16, 24, 32, 48, 64],
        }
    }
}

/// One map-and-agents instance of a sweep (every policy and FOV runs on it).
#[derive(Clone, Debug)]
pub(crate) struct Task {
    pub map: String,
    pub agents: usize,
    pub instance: u64,
    pub scenario: Option<String>,
    pub default_max_steps: u32,
    pub source: Source,
}

#[derive(Clone, Debug)]
pub(crate) enum Source {
    TestSet {
        dir: PathBuf,
        size: u32,
        instance: u32,
    },
    MovingAi {
        map: Arc<GridMap>,
        scen: Arc<Vec<ScenEntry>>,
    },
    Random {
        size: u32,
        density: f64,
        seed: u64,
    },
}

impl Task {
    /// The map's rows and columns (without loading the instance).
    pub fn map_size(&self) -> (u32, u32) {
        match &self.source {
            Source::TestSet { size, .. } | Source::Random { size, .. } => (*size, *size),
            Source::MovingAi { map, .. } => (map.height(), map.width()),
        }
    }

    /// Loads (or generates) the instance.
    pub fn load(&self) -> Result<Instance, BenchError> {
        match &self.source {
            Source::TestSet {
                dir,
                size,
                instance,
            } => {
                let t = TestSetInstance::load(dir, *size, self.agents, *instance)?;
                Ok(Instance {
                    map: t.map,
                    agents: t.agents,
                })
            }
            Source::MovingAi { map, scen } => {
                let entries = &scen[..self.agents];
                Ok(Instance {
                    map: (**map).clone(),
                    agents: AgentPlacement {
                        starts: entries.iter().map(|e| e.start).collect(),
                        goals: entries.iter().map(|e| e.goal).collect(),
                    },
                })
            }
            Source::Random {
                size,
                density,
                seed,
            } => {
                let mut rng = stream(
                    *seed,
                    &random_purpose(*size, *density, self.agents),
                    self.instance,
                );
                let (map, agents) =
                    generate_instance(*size, *size, *density, self.agents, &mut rng)?;
                Ok(Instance { map, agents })
            }
        }
    }
}

/// The stream purpose of a random instance: one stream per (size, density, agents), indexed
/// by the instance number.
pub(crate) fn random_purpose(size: u32, density: f64, agents: usize) -> String {
    format!("bench.random.{size}x{size}.d{density}.{agents}a")
}

fn data_error(path: &Path, message: impl Into<String>, fix: impl Into<String>) -> BenchError {
    BenchError::Data {
        path: path.to_path_buf(),
        message: message.into(),
        fix: fix.into(),
    }
}

fn folder_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().is_dir())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

/// How a sweep names its suite, as `panofleet bench` and the Python package's `bench` take it
/// (`None` or empty: not given).
#[derive(Clone, Debug, Default)]
pub struct SuiteChoice {
    /// `dcc-testset` (or `dcc`), `movingai`, `random` or `pogema`; `None`: movingai when maps
    /// or scenarios are given, random with a density, else dcc-testset.
    pub name: Option<String>,
    /// The folder holding `dcc-testset/`, `movingai/` and `pogema/`.
    pub data: PathBuf,
    /// Map sides (dcc-testset: 40, 80; random: 80).
    pub sizes: Option<Vec<u64>>,
    /// Obstacle share of a random map (0.3).
    pub density: Option<f64>,
    /// POGEMA sets (`random`).
    pub sets: Option<Vec<String>>,
    /// MovingAI `.map` files or names.
    pub maps: Vec<String>,
    /// MovingAI `.scen` files or names.
    pub scens: Vec<String>,
}

impl Suite {
    /// The suite `choice` names, with the defaults above; a setting that belongs to another
    /// suite, a missing data folder, a map side over the limit or an unknown name is an
    /// error naming the flag.
    pub fn choose(choice: &SuiteChoice) -> Result<Suite, BenchError> {
        let c = choice;
        let name = match c.name.as_deref() {
            Some(s) => s.to_ascii_lowercase(),
            None if !c.maps.is_empty() || !c.scens.is_empty() => "movingai".into(),
            None if c.density.is_some() => "random".into(),
            None => "dcc-testset".into(),
        };
        // MovingAI maps and scenarios given as files need no data folder.
        let all_files = c
            .maps
            .iter()
            .chain(&c.scens)
            .all(|f| Path::new(f).is_file());
        let needs_data = name == "dcc-testset"
            || name == "dcc"
            || name == "pogema"
            || (name == "movingai" && (c.maps.is_empty() || !all_files));
        if needs_data && !c.data.is_dir() {
            return Err(argument(
                &format!("--data {}", c.data.display()),
                "the data folder does not exist",
                "pass --data DIR (the folder holding dcc-testset/, movingai/ and pogema/) or set PANOFLEET_SHARED",
            ));
        }
        let reject = |flag: &str, given: bool| -> Result<(), BenchError> {
            if given {
                Err(argument(
                    flag,
                    format!("does not apply to the {name} suite"),
                    "drop it or choose the suite it belongs to",
                ))
            } else {
                Ok(())
            }
        };
        let sizes = |default: &[u32]| -> Result<Vec<u32>, BenchError> {
            match &c.sizes {
                None => Ok(default.to_vec()),
                Some(v) => v
                    .iter()
                    .map(|&s| {
                        u32::try_from(s)
                            .ok()
                            .filter(|s| *s as u64 <= limits::BENCH_MAP_SIDE)
                            .ok_or_else(|| {
                                argument(
                                    "--sizes",
                                    format!(
                                        "{s} is more than the limit of {} cells a side (a map of at most {} cells)",
                                        limits::BENCH_MAP_SIDE,
                                        limits::MAP_CELLS
                                    ),
                                    "use smaller maps",
                                )
                            })
                    })
                    .collect(),
            }
        };
        if name != "pogema" {
            reject("--sets", c.sets.is_some())?;
        }
        if name != "movingai" {
            reject("--map", !c.maps.is_empty())?;
            reject("--scen", !c.scens.is_empty())?;
        }
        if name != "random" {
            reject("--density", c.density.is_some())?;
        }
        match name.as_str() {
            "dcc-testset" | "dcc" => Ok(Suite::DccTestSet {
                dir: c.data.join("dcc-testset"),
                sizes: sizes(&[40, 80])?,
            }),
            "movingai" => {
                reject("--sizes", c.sizes.is_some())?;
                let maps = c
                    .maps
                    .iter()
                    .map(|m| resolve_movingai_file(&c.data, m, "map"))
                    .collect::<Result<Vec<_>, _>>()?;
                let scens = c
                    .scens
                    .iter()
                    .map(|s| resolve_movingai_file(&c.data, s, "scen"))
                    .collect::<Result<Vec<_>, _>>()?;
                Ok(Suite::MovingAi { maps, scens })
            }
            "pogema" => {
                reject("--sizes", c.sizes.is_some())?;
                Ok(Suite::Pogema {
                    dir: c.data.join("pogema"),
                    sets: c.sets.clone().unwrap_or_else(|| vec!["random".into()]),
                })
            }
            "random" => Ok(Suite::Random {
                sizes: sizes(&[80])?,
                density: c.density.unwrap_or(0.3),
            }),
            other => Err(argument(
                &format!("--suite {other}"),
                "unknown suite",
                "use dcc-testset, movingai, random or pogema",
            )),
        }
    }

    /// The files and folders the suite reads (what the sweep's output must not be).
    pub fn inputs(&self) -> Vec<(&'static str, &Path)> {
        match self {
            Suite::DccTestSet { dir, .. } => vec![("test-set folder", dir.as_path())],
            Suite::Pogema { dir, .. } => vec![("POGEMA folder", dir.as_path())],
            Suite::MovingAi { maps, scens } => maps
                .iter()
                .map(|m| ("map", m.as_path()))
                .chain(scens.iter().map(|s| ("scenario", s.as_path())))
                .collect(),
            Suite::Random { .. } => Vec::new(),
        }
    }
}

fn argument(flag: &str, message: impl Into<String>, fix: &str) -> BenchError {
    BenchError::Argument {
        flag: flag.into(),
        message: message.into(),
        fix: fix.into(),
    }
}

/// A `--map` or `--scen` argument as a file: the path itself when it exists, else the same
/// path under `data`, else (for a bare name such as `random-32-32-20`) the MovingAI layout
/// `data/movingai/<name>/<name>.<ext>`.
pub fn resolve_movingai_file(data: &Path, text: &str, ext: &str) -> Result<PathBuf, BenchError> {
    let given = PathBuf::from(text);
    let name = given
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let map_name = name.split("-random-").next().unwrap_or(&name).to_string();
    let with_ext = if given.extension().is_some() {
        given.clone()
    } else {
        given.with_extension(ext)
    };
    let candidates = [
        with_ext.clone(),
        data.join(&with_ext),
        data.join("movingai").join(&with_ext),
        data.join("movingai")
            .join(&map_name)
            .join(with_ext.file_name().unwrap_or_default()),
    ];
    candidates
        .iter()
        .find(|p| p.is_file())
        .cloned()
        .ok_or_else(|| {
            data_error(
                &given,
                format!("no such .{ext} file (also looked under {})", data.join("movingai").display()),
                format!("give a path to the .{ext} file, or a name under DATA/movingai/ such as random-32-32-20"),
            )
        })
}

/// The instances of `suite` for these agent counts and (optional) instance numbers.
pub(crate) fn tasks(
    suite: &Suite,
    agents: &[usize],
    instances: Option<&[u64]>,
    seed: u64,
) -> Result<Vec<Task>, BenchError> {
    match suite {
        Suite::DccTestSet { dir, sizes } => testset_tasks(dir, sizes, agents, instances),
        Suite::MovingAi { maps, scens } => movingai_tasks(maps, scens, agents, instances),
        Suite::Pogema { dir, sets } => pogema_tasks(dir, sets, agents, instances),
        Suite::Random { sizes, density } => {
            if !(0.0..1.0).contains(density) {
                return Err(BenchError::Argument {
                    flag: "--density".into(),
                    message: format!("{density} is not a probability below 1"),
                    fix: "use a value in [0, 1), e.g. --density 0.3".into(),
                });
            }
            let default: Vec<u64> = (0..500).collect();
            let instances = instances.unwrap_or(&default);
            let count = sizes.len() as u128 * agents.len() as u128 * instances.len() as u128;
            let limit = panofleet_engine::limits::SWEEP_EPISODES;
            if count > limit as u128 {
                return Err(BenchError::Argument {
                    flag: "--instances".into(),
                    message: format!(
                        "{} sizes × {} agent counts × {} instances are {count} instances, more than the limit of {limit} episodes a sweep",
                        sizes.len(),
                        agents.len(),
                        instances.len()
                    ),
                    fix: "select fewer instances or agent counts, or run the parts into separate folders and merge them".into(),
                });
            }
            let mut out = Vec::new();
            for &size in sizes {
                if size < 2 {
                    return Err(BenchError::Argument {
                        flag: "--size".into(),
                        message: format!("a {size}x{size} map is too small"),
                        fix: "use sides of at least 2, e.g. --size 80".into(),
                    });
                }
                for &n in agents {
                    for &k in instances {
                        out.push(Task {
                            map: format!("random-{size}x{size}-d{density}"),
                            agents: n,
                            instance: k,
                            scenario: None,
                            default_max_steps: THESIS_MAX_STEPS,
                            source: Source::Random {
                                size,
                                density: *density,
                                seed,
                            },
                        });
                    }
                }
            }
            Ok(out)
        }
    }
}

fn testset_tasks(
    dir: &Path,
    sizes: &[u32],
    agents: &[usize],
    instances: Option<&[u64]>,
) -> Result<Vec<Task>, BenchError> {
    if !dir.is_dir() {
        return Err(data_error(
            dir,
            "the DCC test-set folder does not exist",
            "pass --data DIR (the folder holding dcc-testset/) or set PANOFLEET_SHARED",
        ));
    }
    let mut out = Vec::new();
    for &size in sizes {
        for &n in agents {
            let set = dir.join(format!("{size}x{size}-{n}a"));
            if !set.is_dir() {
                return Err(data_error(
                    &set,
                    format!("the test set has no {size}x{size} maps with {n} agents"),
                    format!(
                        "choose --sizes and --agents among the sets present: {}",
                        folder_names(dir).join(", ")
                    ),
                ));
            }
            let numbers: Vec<u64> = match instances {
                Some(v) => v.to_vec(),
                None => {
                    let count = std::fs::read_dir(&set)
                        .map(|rd| {
                            rd.filter_map(|e| e.ok())
                                .filter(|e| e.path().extension().is_some_and(|x| x == "map"))
                                .count()
                        })
                        .unwrap_or(0);
                    (0..count as u64).collect()
                }
            };
            for k in numbers {
                let (map_path, scen_path) = testset_paths(dir, size, n, k as u32);
                for p in [&map_path, &scen_path] {
                    if k > u32::MAX as u64 || !p.is_file() {
                        return Err(data_error(
                            p,
                            format!("instance {k} of the {size}x{size}-{n}a set is missing"),
                            "choose --instances among the files present (the shipped sets hold 0..100)",
                        ));
                    }
                }
                out.push(Task {
                    map: format!("dcc-{size}x{size}"),
                    agents: n,
                    instance: k,
                    scenario: None,
                    default_max_steps: THESIS_MAX_STEPS,
                    source: Source::TestSet {
                        dir: dir.to_path_buf(),
                        size,
                        instance: k as u32,
                    },
                });
            }
        }
    }
    Ok(out)
}

fn pogema_tasks(
    dir: &Path,
    sets: &[String],
    agents: &[usize],
    instances: Option<&[u64]>,
) -> Result<Vec<Task>, BenchError> {
    let mut out = Vec::new();
    for set in sets {
        let folder = dir.join(set).join("instances");
        let mut maps: Vec<PathBuf> = std::fs::read_dir(&folder)
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|x| x == "map"))
                    .collect()
            })
            .map_err(|_| {
                data_error(
                    &folder,
                    format!("the POGEMA set {set:?} has no instances folder here"),
                    format!(
                        "pass --data DIR (the folder holding pogema/) and --sets among: {}",
                        folder_names(dir).join(", ")
                    ),
                )
            })?;
        maps.sort();
        for (k, map_path) in maps.iter().enumerate() {
            let k = k as u64;
            if instances.is_some_and(|v| !v.contains(&k)) {
                continue;
            }
            let scen_path = folder.join(format!("{}-random-0.scen", stem(map_path)));
            let map = Arc::new(read_map(map_path)?);
            let entries = read_scen(&scen_path)?;
            let max_agents = agents.iter().copied().max().unwrap_or(0);
            if entries.len() < max_agents {
                return Err(data_error(
                    &scen_path,
                    format!(
                        "it lists {} agents, fewer than --agents {max_agents}",
                        entries.len()
                    ),
                    "POGEMA's instances have up to 64 agents",
                ));
            }
            let entries = Arc::new(entries);
            for &n in agents {
                out.push(Task {
                    map: format!("pogema-{set}"),
                    agents: n,
                    instance: k,
                    scenario: Some(stem(map_path)),
                    default_max_steps: POGEMA_MAX_STEPS,
                    source: Source::MovingAi {
                        map: map.clone(),
                        scen: entries.clone(),
                    },
                });
            }
        }
    }
    if out.is_empty() {
        return Err(BenchError::Argument {
            flag: "--instances".into(),
            message: "no POGEMA map matches the selected instance numbers".into(),
            fix: "POGEMA instances are the maps' numbers 0..128, e.g. --instances 0..128".into(),
        });
    }
    Ok(out)
}

fn stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// The trailing number of a scenario file's stem (`…-random-7` → 7).
fn trailing_number(stem: &str) -> Option<u64> {
    let digits: String = stem
        .chars()
        .rev()
        .take_while(|c| c.is_ascii_digit())
        .collect::<Vec<_>>()
        .into_iter()
        .rev()
        .collect();
    if digits.is_empty() {
        return None;
    }
    digits.parse().ok()
}

fn movingai_tasks(
    maps: &[PathBuf],
    scens: &[PathBuf],
    agents: &[usize],
    instances: Option<&[u64]>,
) -> Result<Vec<Task>, BenchError> {
    if maps.is_empty() {
        return Err(BenchError::Argument {
            flag: "--map".into(),
            message: "the movingai suite needs at least one map".into(),
            fix: "pass --map random-32-32-20 (a name under DATA/movingai/) or --map FILE.map"
                .into(),
        });
    }
    let mut loaded: Vec<(PathBuf, Arc<GridMap>, Vec<PathBuf>)> = Vec::new();
    for m in maps {
        let map = read_map(m)?;
        loaded.push((m.clone(), Arc::new(map), Vec::new()));
    }
    if scens.is_empty() {
        for (path, _, list) in &mut loaded {
            let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
            let prefix = format!("{}-random-", stem(path));
            let mut found: Vec<PathBuf> = std::fs::read_dir(if dir.as_os_str().is_empty() {
                Path::new(".")
            } else {
                &dir
            })
            .map(|rd| {
                rd.filter_map(|e| e.ok())
                    .map(|e| e.path())
                    .filter(|p| {
                        p.extension().is_some_and(|x| x == "scen") && stem(p).starts_with(&prefix)
                    })
                    .collect()
            })
            .unwrap_or_default();
            found.sort_by_key(|p| (trailing_number(&stem(p)), p.clone()));
            if found.is_empty() {
                return Err(data_error(
                    path,
                    format!("no {prefix}<k>.scen files lie beside the map"),
                    "pass the scenario files with --scen FILE.scen …",
                ));
            }
            *list = found;
        }
    } else {
        for s in scens {
            let entries = read_scen(s)?;
            let Some(first) = entries.first() else {
                return Err(data_error(
                    s,
                    "the scenario file lists no agents",
                    "use a complete .scen file",
                ));
            };
            let target = if loaded.len() == 1 {
                Some(0)
            } else {
                loaded.iter().position(|(p, _, _)| {
                    p.file_name()
                        .map(|n| n.to_string_lossy().into_owned())
                        .as_deref()
                        == Path::new(&first.map)
                            .file_name()
                            .map(|n| n.to_string_lossy())
                            .as_deref()
                })
            };
            let Some(i) = target else {
                return Err(data_error(
                    s,
                    format!(
                        "its lines name the map {:?}, which is not among the --map files",
                        first.map
                    ),
                    "add that map with --map, or pass only the scenarios of the given maps",
                ));
            };
            loaded[i].2.push(s.clone());
        }
    }
    let mut out = Vec::new();
    for (map_path, map, scen_paths) in &loaded {
        let label = stem(map_path);
        let mut seen: Vec<(u64, PathBuf)> = Vec::new();
        for (pos, sp) in scen_paths.iter().enumerate() {
            let number = trailing_number(&stem(sp)).unwrap_or(pos as u64);
            if let Some((_, other)) = seen.iter().find(|(k, _)| *k == number) {
                return Err(data_error(
                    sp,
                    format!(
                        "it gives instance {number} of {label}, as {} does",
                        other.display()
                    ),
                    "bench scenario files of one kind per run (e.g. only the random-k ones), or use separate --out folders",
                ));
            }
            seen.push((number, sp.clone()));
            if instances.is_some_and(|v| !v.contains(&number)) {
                continue;
            }
            let entries = read_scen(sp)?;
            for e in &entries {
                if e.width != map.width() || e.height != map.height() {
                    return Err(BenchError::Data {
                        path: sp.clone(),
                        message: format!(
                            "line {} is for a {}x{} map but {} is {}x{}",
                            e.line,
                            e.width,
                            e.height,
                            map_path.display(),
                            map.width(),
                            map.height()
                        ),
                        fix: "use the .scen files that belong to the map".into(),
                    });
                }
            }
            let max_agents = agents.iter().copied().max().unwrap_or(0);
            check_scenario(sp, map, &entries[..max_agents.min(entries.len())])?;
            if entries.len() < max_agents {
                return Err(data_error(
                    sp,
                    format!(
                        "it lists {} agents, fewer than --agents {max_agents}",
                        entries.len()
                    ),
                    format!("use at most {} agents with this scenario", entries.len()),
                ));
            }
            let entries = Arc::new(entries);
            let default_max_steps = THESIS_MAX_STEPS.max(2 * (map.width() + map.height()));
            for &n in agents {
                out.push(Task {
                    map: label.clone(),
                    agents: n,
                    instance: number,
                    scenario: Some(stem(sp)),
                    default_max_steps,
                    source: Source::MovingAi {
                        map: map.clone(),
                        scen: entries.clone(),
                    },
                });
            }
        }
    }
    if out.is_empty() {
        return Err(BenchError::Argument {
            flag: "--instances".into(),
            message: "no scenario file matches the selected instance numbers".into(),
            fix: "MovingAI instances are the k of <map>-random-<k>.scen, e.g. --instances 1..=12"
                .into(),
        });
    }
    Ok(out)
}

/// Checks the lines of a scenario that a sweep uses against its map: starts and goals inside
/// the map, on free cells, distinct, each goal reachable from its start. An error names the
/// file and the line (not the policy that would have been built on it).
fn check_scenario(path: &Path, map: &GridMap, entries: &[ScenEntry]) -> Result<(), BenchError> {
    let origin = Origin::File(path.to_path_buf());
    let at = |e: &ScenEntry, message: String, fix: &str| MapError::Syntax {
        origin: origin.clone(),
        line: e.line,
        col: 1,
        message,
        fix: fix.into(),
    };
    let (component, _) = map.components();
    let mut starts = std::collections::HashMap::new();
    let mut goals = std::collections::HashMap::new();
    for (i, e) in entries.iter().enumerate() {
        for (cell, what) in [(e.start, "start"), (e.goal, "goal")] {
            if !map.contains(cell) {
                return Err(at(
                    e,
                    format!(
                        "the {what} {cell} (agent {i}) is outside the {}x{} map",
                        map.height(),
                        map.width()
                    ),
                    "use the .scen file that belongs to the map",
                )
                .into());
            }
            if map.is_blocked(cell) {
                return Err(at(
                    e,
                    format!("the {what} {cell} (agent {i}) is on an obstacle of the map"),
                    "use the .scen file that belongs to the map",
                )
                .into());
            }
        }
        if let Some(j) = starts.insert(e.start, i) {
            return Err(at(
                e,
                format!("agents {j} and {i} both start on {}", e.start),
                "give every agent its own start",
            )
            .into());
        }
        if let Some(j) = goals.insert(e.goal, i) {
            return Err(at(
                e,
                format!("agents {j} and {i} share the goal {}", e.goal),
                "give every agent its own goal",
            )
            .into());
        }
        if component[map.index(e.start)] != component[map.index(e.goal)] {
            return Err(at(
                e,
                format!(
                    "the goal {} (agent {i}) cannot be reached from the start {}",
                    e.goal, e.start
                ),
                "use the .scen file that belongs to the map",
            )
            .into());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenario_numbers_come_from_the_file_stem() {
        assert_eq!(trailing_number("random-32-32-20-random-7"), Some(7));
        assert_eq!(trailing_number("den520d-even-12"), Some(12));
        assert_eq!(trailing_number("mine"), None);
    }
}
