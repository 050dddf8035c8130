//! A whole Theta-IMU recording (`panofleet thetaimu`): finds each robot's 360° video camera
//! (its first ERP camera with a frame-rate schedule), tells the capture plugin which frames
//! not to render (before the video starts, already on disk, of cameras not recorded), runs
//! the scene tick by tick into a [`ThetaImuSession`], and keeps the folder's resumable
//! manifest (`thetaimu.json`) current.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use panofleet_capture::{CaptureConfig, CaptureOutbox};
use panofleet_engine::camera::{Camera360, CameraId, CaptureSchedule};
use panofleet_engine::components::{AgentId, MountPose, MountedOn};
use panofleet_engine::io::{RunFolder, RunFolderError, same_fingerprint};
use panofleet_engine::sim::Sim;
use serde_json::json;

use crate::session::{
    CameraRig, ErpFrame, SessionError, SessionOptions, ThetaImuSession, TrackSummary,
};

/// Name of the manifest in the output folder.
pub const MANIFEST: &str = "thetaimu.json";
/// The manifest's format tag.
const FORMAT: &str = "panofleet thetaimu recording v1";

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The output folder cannot hold this recording.
    #[error(transparent)]
    Folder(#[from] RunFolderError),
    /// The session failed (no IMU, a file, an export).
    #[error(transparent)]
    Session(#[from] SessionError),
}

/// How to record.
#[derive(Clone, Debug)]
pub struct RecordingOptions {
    /// The session's settings (output folder, robots, video start, exports, resume).
    pub session: SessionOptions,
    /// Identifies the scene and options; a resume must match it.
    pub fingerprint: u64,
    /// The scene file, as the manifest names it.
    pub scene: String,
}

/// What a recording tells its caller while it runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RecordingEvent {
    /// Something the user should know before the run (a robot recorded without video, and
    /// why).
    Note(String),
    /// A tick ran.
    Tick {
        /// Ticks run.
        tick: u32,
        /// Frames handed to the session so far.
        frames: u64,
    },
}

/// Each robot's first 360° camera with a frame-rate schedule (camera id and rig), the ids of
/// the cameras that are not recorded, and the (camera, robot) pairs whose camera does not
/// capture at a frame rate.
type Cameras = (BTreeMap<u32, (u32, CameraRig)>, Vec<u32>, Vec<(u32, u32)>);

fn video_cameras(sim: &mut Sim) -> Cameras {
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
    (cameras, other_cameras, not_video)
}

/// Records `sim` (built with the capture plugin, before its first tick) to the end of its
/// episode into `options.session.out`, one summary per recorded robot; `events` hears the
/// notes before the run and every tick.
pub fn record(
    sim: &mut Sim,
    options: &RecordingOptions,
    events: &mut dyn FnMut(RecordingEvent),
) -> Result<Vec<TrackSummary>, RecordingError> {
    let session_options = &options.session;
    let folder = RunFolder::new(&session_options.out, MANIFEST, FORMAT);
    // Held to the end of the recording: a second one into the folder is refused.
    let (_, _lock) = folder.open_locked(
        session_options.resume,
        "recording",
        same_fingerprint(options.fingerprint),
    )?;
    let (cameras, other_cameras, not_video) = video_cameras(sim);
    let rigs: BTreeMap<u32, CameraRig> = cameras.iter().map(|(a, (_, r))| (*a, *r)).collect();
    let mut session = ThetaImuSession::new(sim, session_options.clone(), &rigs)?;
    let recorded = session.agents();
    for a in &recorded {
        if !rigs.contains_key(a) {
            events(RecordingEvent::Note(
                match not_video.iter().find(|(_, agent)| agent == a) {
                    Some((cam, _)) => format!(
                        "agent {a}: camera {cam} does not capture at a frame rate; give it `every: Hz(15)` to record video — recording IMU only"
                    ),
                    None => format!(
                        "agent {a} carries no 360° camera; recording IMU only (add `cameras: [(mount: Agent({a}), every: Hz(15))]` for video)"
                    ),
                },
            ));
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
                    ((*j as f64) * 1e9 / rig.rate_hz).round()
                        < session_options.video_start_ns as f64
                })
                .count() as u32;
            let on_disk = if session_options.resume {
                session.frames_on_disk(*agent)
            } else {
                0
            };
            config.skip_below.insert(*id, before + on_disk);
        }
    }
    let manifest = json!({
        "scene": options.scene,
        "fingerprint": format!("{:016x}", options.fingerprint),
        "agents": recorded,
        "complete": false,
    });
    folder.write(manifest.clone())?;
    let camera_agent: BTreeMap<u32, u32> = cameras.iter().map(|(a, (id, _))| (*id, *a)).collect();
    let (mut ticks, mut frames_seen) = (0u32, 0u64);
    while sim.tick() {
        ticks += 1;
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
        session.record_tick(sim, &frames)?;
        events(RecordingEvent::Tick {
            tick: ticks,
            frames: frames_seen,
        });
    }
    let tracks = session.finish()?;
    let mut done = manifest;
    done["complete"] = json!(true);
    folder.write(done)?;
    Ok(tracks)
}
