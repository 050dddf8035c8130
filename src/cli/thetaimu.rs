//! `panofleet thetaimu <scene.ron> --out DIR`: records IMU + 360° video in the Theta-IMU
//! format (thesis chapter 4, Appendix B): each selected robot's IMU stream, synchronised
//! onto gyro timestamps, and the ERP frames of its 360° camera (rendered by the capture
//! plugin at the camera's frame rate), with the true and the estimated frame offset t_s,
//! optionally exported for Kalibr / EuRoC tools. A progress bar shows the ticks; `--resume`
//! reuses the frames an interrupted run left on disk.

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use panofleet_capture::session::fingerprint;
use panofleet_capture::{CaptureConfig, CaptureOutbox};
use panofleet_engine::bevy_ecs::prelude::*;
use panofleet_engine::camera::{Camera360, CameraId, CaptureSchedule};
use panofleet_engine::io::write_atomic;
use panofleet_engine::prelude::*;

use crate::DefaultPlugins;
use panofleet_thetaimu::session::{
    Alignment, CameraRig, ErpFrame, SessionOptions, ThetaImuSession,
};

use super::CliError;

/// Which offset the exported frame timestamps use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AlignArg {
    /// The automatic estimate (the true offset when it cannot be estimated).
    Estimated,
    /// The simulator's true offset.
    True,
}

/// Arguments of `panofleet thetaimu`.
#[derive(Args, Debug)]
pub struct ThetaImuArgs {
    /// The scene file (RON) with `imus` and, for video, an ERP camera with `every: Hz(…)`.
    scene: PathBuf,
    /// Output folder (one `agent_<id>` recording per robot).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Record only this robot (repeatable; default: every robot with an IMU).
    #[arg(long = "agent", value_name = "ID")]
    agents: Vec<u32>,
    /// The video starts this many simulated seconds after the IMU.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    video_start: f64,
    /// Also write the EuRoC / Kalibr export (`agent_<id>/euroc`).
    #[arg(long)]
    euroc: bool,
    /// The offset applied to frame times in the exports.
    #[arg(long, value_enum, default_value_t = AlignArg::Estimated)]
    align: AlignArg,
    /// Continue an interrupted recording in `--out` (frames on disk are not rendered again).
    #[arg(long)]
    resume: bool,
    /// Override the scene's max_steps.
    #[arg(long)]
    max_steps: Option<u32>,
    /// Threads for rendering and the data-parallel systems (results do not depend on it).
    #[arg(long, default_value_t = 1)]
    threads: usize,
}

const MANIFEST: &str = "thetaimu.json";

/// Runs `panofleet thetaimu`.
pub fn run(args: ThetaImuArgs) -> Result<(), CliError> {
    if !(args.video_start >= 0.0 && args.video_start.is_finite()) {
        return Err(CliError::Usage(format!(
            "--video-start must be a number of seconds ≥ 0, found {}",
            args.video_start
        )));
    }
    let mut scene = Scene::load(&args.scene).map_err(SimError::from)?;
    if let Some(m) = args.max_steps {
        if m == 0 {
            return Err(CliError::Usage("--max-steps must be at least 1".into()));
        }
        scene.max_steps = m;
    }
    let print = format!(
        "{:016x}",
        fingerprint(&[
            scene.source.text.as_bytes(),
            format!(
                "{:?} {} {} {:?} {}",
                args.agents, args.video_start, args.euroc, args.align, scene.max_steps
            )
            .as_bytes(),
        ])
    );
    let manifest = args.out.join(MANIFEST);
    let non_empty = std::fs::read_dir(&args.out).is_ok_and(|mut d| d.next().is_some());
    if non_empty {
        if !args.resume {
            return Err(CliError::Usage(format!(
                "{}: the output folder is not empty; choose an empty folder, or pass --resume to continue the recording written there",
                args.out.display()
            )));
        }
        let text = std::fs::read_to_string(&manifest).unwrap_or_default();
        let m: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
        if m["fingerprint"].as_str() != Some(print.as_str()) {
            return Err(CliError::Usage(format!(
                "{}: cannot resume: the recording there was made from another scene or other options (or the manifest is missing); use a new --out folder",
                manifest.display()
            )));
        }
    }
    let max_steps = scene.max_steps;
    let mut sim = Sim::builder(scene)
        .add_plugins(DefaultPlugins)
        .threads(args.threads)
        .build()?;
    // Each robot's first 360° camera with a frame-rate schedule.
    let world = sim.world_mut();
    let agent_of: BTreeMap<Entity, u32> = world
        .query::<(Entity, &AgentId)>()
        .iter(world)
        .map(|(e, id)| (e, id.0))
        .collect();
    let mut cameras: BTreeMap<u32, (u32, CameraRig)> = BTreeMap::new();
    let mut other_cameras = Vec::new();
    let mut not_video = Vec::new();
    for (id, erp, schedule, mount, on) in world
        .query::<(
            &CameraId,
            &Camera360,
            &CaptureSchedule,
            &MountPose,
            Option<&MountedOn>,
        )>()
        .iter(world)
    {
        let Some(&agent) = on.and_then(|m| agent_of.get(&m.0)) else {
            other_cameras.push(id.0);
            continue;
        };
        let CaptureSchedule::FrameRate(hz) = *schedule else {
            not_video.push((id.0, agent));
            other_cameras.push(id.0);
            continue;
        };
        let rig = CameraRig {
            width: erp.width,
            height: erp.height,
            rate_hz: hz,
            mount: *mount,
        };
        match cameras.get(&agent) {
            Some((other, _)) if *other < id.0 => other_cameras.push(id.0),
            Some((other, _)) => {
                other_cameras.push(*other);
                cameras.insert(agent, (id.0, rig));
            }
            None => {
                cameras.insert(agent, (id.0, rig));
            }
        }
    }
    let rigs: BTreeMap<u32, CameraRig> = cameras.iter().map(|(a, (_, r))| (*a, *r)).collect();
    let mut options = SessionOptions::new(&args.out);
    options.agents = (!args.agents.is_empty()).then(|| args.agents.clone());
    options.video_start_ns = (args.video_start * 1e9).round() as u64;
    options.euroc = args.euroc;
    options.align = match args.align {
        AlignArg::Estimated => Alignment::Estimated,
        AlignArg::True => Alignment::True,
    };
    options.resume = args.resume;
    let mut session = ThetaImuSession::new(&mut sim, options.clone(), &rigs)
        .map_err(|e| CliError::Usage(format!("{}: {e}", args.scene.display())))?;
    let recorded = session.agents();
    for a in &recorded {
        if !rigs.contains_key(a) {
            match not_video.iter().find(|(_, agent)| agent == a) {
                Some((cam, _)) => eprintln!(
                    "note: agent {a}: camera {cam} does not capture at a frame rate; give it `every: Hz(15)` to record video — recording IMU only"
                ),
                None => eprintln!(
                    "note: agent {a} carries no 360° camera; recording IMU only (add `cameras: [(mount: Agent({a}), every: Hz(15))]` for video)"
                ),
            }
        }
    }
    // Frames to skip: those before the video starts, those on disk (resume), and those of
    // cameras that are not recorded.
    if let Some(mut config) = sim.world_mut().get_resource_mut::<CaptureConfig>() {
        for id in &other_cameras {
            config.skip_below.insert(*id, u32::MAX);
        }
        for (agent, (id, rig)) in &cameras {
            if !recorded.contains(agent) {
                config.skip_below.insert(*id, u32::MAX);
                continue;
            }
            let before = (0u32..)
                .take_while(|j| {
                    ((*j as f64) * 1e9 / rig.rate_hz).round() < options.video_start_ns as f64
                })
                .count() as u32;
            let on_disk = if args.resume {
                session.frames_on_disk(*agent)
            } else {
                0
            };
            config.skip_below.insert(*id, before + on_disk);
        }
    }
    std::fs::create_dir_all(&args.out).map_err(|source| CliError::Write {
        path: args.out.clone(),
        source,
    })?;
    let manifest_json = serde_json::json!({
        "format": "panofleet thetaimu recording v1",
        "scene": args.scene.display().to_string(),
        "fingerprint": print,
        "agents": recorded,
        "complete": false,
    });
    write_atomic(&manifest, |w| {
        serde_json::to_writer_pretty(w, &manifest_json).map_err(std::io::Error::other)
    })
    .map_err(|source| CliError::Write {
        path: manifest.clone(),
        source,
    })?;
    let camera_agent: BTreeMap<u32, u32> = cameras.iter().map(|(a, (id, _))| (*id, *a)).collect();
    let bar = ProgressBar::new(max_steps as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} ticks ({eta})")
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar.set_message("recording");
    let mut frames_seen = 0u64;
    while sim.tick() {
        let outbox = sim
            .world_mut()
            .get_resource_mut::<CaptureOutbox>()
            .map(|mut o| std::mem::take(&mut o.frames))
            .unwrap_or_default();
        let frames: Vec<ErpFrame> = outbox
            .iter()
            .filter_map(|f| {
                let agent = *camera_agent.get(&f.camera)?;
                Some(ErpFrame {
                    agent,
                    time_ns: f.time_ns,
                    rgb: f.image.as_ref().map(|i| i.rgb.as_slice()),
                })
            })
            .collect();
        frames_seen += frames.len() as u64;
        session
            .record_tick(&mut sim, &frames)
            .map_err(|e| CliError::Usage(e.to_string()))?;
        bar.inc(1);
        bar.set_message(format!("recording ({frames_seen} frames)"));
    }
    bar.finish_and_clear();
    let summaries = session
        .finish()
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let mut done = manifest_json;
    done["complete"] = serde_json::json!(true);
    write_atomic(&manifest, |w| {
        serde_json::to_writer_pretty(w, &done).map_err(std::io::Error::other)
    })
    .map_err(|source| CliError::Write {
        path: manifest.clone(),
        source,
    })?;
    for s in &summaries {
        println!(
            "agent {:<3} {}: {} IMU samples ({:.1} Hz), {} frames",
            s.agent,
            s.dir.display(),
            s.imu_samples,
            s.imu_rate_hz,
            s.frames
        );
        match (&s.estimate, s.true_offset_ns) {
            (Some(Ok(e)), Some(t)) => println!(
                "          t_s true {t} ns, estimated {} ns, error {:+.3} ms (correlation {:.4})",
                e.offset_ns,
                (e.offset_ns - t) as f64 * 1e-6,
                e.correlation
            ),
            (Some(Err(e)), Some(t)) => {
                println!("          t_s true {t} ns; not estimated: {e}")
            }
            _ => {}
        }
    }
    Ok(())
}
