//! Video through the system `ffmpeg`, encoded as lerobot encodes it (AV1 by libsvtav1, yuv420p,
//! GOP 2, CRF 30, preset 12) and decoded by libdav1d to RGB frames.
//!
//! Why a subprocess: ffmpeg's libraries are a large C dependency with an unstable Rust binding;
//! the command line is what lerobot's users already have installed, and the pipe costs little
//! next to AV1 encoding.

use crate::error::{io_err, LeRobotError, Result};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

/// lerobot's GOP size (`g`).
pub const GOP: u32 = 2;
/// lerobot's constant rate factor.
pub const CRF: u32 = 30;
/// lerobot's SVT-AV1 preset.
pub const PRESET: u32 = 12;

/// The environment variable naming the ffmpeg binary (default `ffmpeg` on `PATH`).
pub const FFMPEG_ENV: &str = "CODEGRAPH_FFMPEG";

/// A checked ffmpeg: it has the libsvtav1 encoder and the libdav1d decoder.
#[derive(Clone, Debug)]
pub struct Ffmpeg {
    bin: PathBuf,
    /// `ffprobe` beside it (what reads a video's own frame rate), when there is one.
    probe: Option<PathBuf>,
}

impl Ffmpeg {
    /// Finds ffmpeg (`$CODEGRAPH_FFMPEG` or `ffmpeg`) and checks its AV1 codecs; the error says
    /// how to install it.
    pub fn detect() -> Result<Self> {
        let bin =
            std::env::var_os(FFMPEG_ENV).map_or_else(|| PathBuf::from("ffmpeg"), PathBuf::from);
        let list = |what: &str| -> Result<String> {
            let out = Command::new(&bin)
                .args(["-hide_banner", what])
                .stdin(Stdio::null())
                .output()
                .map_err(|e| {
                    LeRobotError::Ffmpeg(format!(
                        "cannot run {} ({e}): install ffmpeg with libsvtav1 and libdav1d (Debian/Ubuntu: apt install ffmpeg) or set {FFMPEG_ENV}",
                        bin.display()
                    ))
                })?;
            Ok(String::from_utf8_lossy(&out.stdout).into_owned())
        };
        for (what, codec) in [("-encoders", "libsvtav1"), ("-decoders", "libdav1d")] {
            if !list(what)?.split_whitespace().any(|w| w == codec) {
                return Err(LeRobotError::Ffmpeg(format!(
                    "{} has no {codec} ({}); lerobot's AV1 videos need an ffmpeg built with libsvtav1 and libdav1d (Debian/Ubuntu: apt install ffmpeg)",
                    bin.display(),
                    what.trim_start_matches('-')
                )));
            }
        }
        let probe = bin
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .map_or_else(|| PathBuf::from("ffprobe"), |d| d.join("ffprobe"));
        let probe = Command::new(&probe)
            .arg("-version")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
            .then_some(probe);
        if probe.is_none() {
            tracing::warn!(
                "no ffprobe beside {}: videos' frame rates are not checked against the metadata",
                bin.display()
            );
        }
        Ok(Self { bin, probe })
    }

    /// Starts encoding `width x height` RGB frames at `fps` into `path` (written to a temporary
    /// name; [`VideoEncoder::finish`] renames it).
    pub fn encoder(
        &self,
        path: &Path,
        width: usize,
        height: usize,
        fps: u32,
    ) -> Result<VideoEncoder> {
        crate::fsx::ensure_parent(path)?;
        let tmp = crate::fsx::tmp_path(path);
        let mut child = Command::new(&self.bin)
            .args([
                "-hide_banner",
                "-loglevel",
                "error",
                "-y",
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
            ])
            .args([
                "-s",
                &format!("{width}x{height}"),
                "-r",
                &fps.to_string(),
                "-i",
                "-",
            ])
            .args(["-c:v", "libsvtav1", "-pix_fmt", "yuv420p"])
            .args([
                "-g",
                &GOP.to_string(),
                "-crf",
                &CRF.to_string(),
                "-preset",
                &PRESET.to_string(),
            ])
            .args(["-f", "mp4"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(io_err(&self.bin))?;
        let stdin = child.stdin.take();
        let stderr = drain(child.stderr.take());
        Ok(VideoEncoder {
            child,
            stdin,
            stderr,
            tmp,
            path: path.to_owned(),
            frame_len: width * height * 3,
            frames: 0,
        })
    }

    /// The frame rate a video's first stream declares (ffprobe's `r_frame_rate`); `None`
    /// without ffprobe.
    pub fn frame_rate(&self, path: &Path) -> Result<Option<f64>> {
        let Some(probe) = &self.probe else {
            return Ok(None);
        };
        let out = Command::new(probe)
            .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
            .args([
                "stream=r_frame_rate",
                "-of",
                "default=noprint_wrappers=1:nokey=1",
            ])
            .arg(path)
            .stdin(Stdio::null())
            .output()
            .map_err(io_err(probe))?;
        let text = String::from_utf8_lossy(&out.stdout);
        let rate = text.trim().split_once('/').and_then(|(n, d)| {
            let (n, d): (f64, f64) = (n.parse().ok()?, d.parse().ok()?);
            (d > 0.0).then(|| n / d)
        });
        match rate {
            Some(r) if out.status.success() => Ok(Some(r)),
            _ => Err(LeRobotError::Ffmpeg(format!(
                "{}: no frame rate ({})",
                path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            ))),
        }
    }

    /// Decodes `frames` frames from `start_s` of an AV1 video of `width x height` into RGB
    /// frames. A video of another size is an error, never rescaled (its metadata is wrong).
    pub fn decode(
        &self,
        path: &Path,
        start_s: f64,
        frames: usize,
        width: usize,
        height: usize,
    ) -> Result<Vec<Vec<u8>>> {
        let mut cmd = Command::new(&self.bin);
        cmd.args(["-hide_banner", "-loglevel", "error", "-c:v", "libdav1d"]);
        if start_s > 0.0 {
            cmd.args(["-ss", &format!("{start_s:.6}")]);
        }
        let out = cmd
            .arg("-i")
            .arg(path)
            .args([
                "-frames:v",
                &frames.to_string(),
                "-f",
                "rawvideo",
                "-pix_fmt",
                "rgb24",
            ])
            .arg("-")
            .stdin(Stdio::null())
            .output()
            .map_err(io_err(&self.bin))?;
        if !out.status.success() {
            return Err(LeRobotError::Ffmpeg(format!(
                "decoding {}: {}",
                path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let frame_len = width * height * 3;
        if out.stdout.len() % frame_len.max(1) != 0 {
            return Err(LeRobotError::Invalid(format!(
                "{}: its frames are not {width}x{height}, the size its metadata gives",
                path.display()
            )));
        }
        let got: Vec<Vec<u8>> = out
            .stdout
            .chunks_exact(frame_len)
            .map(<[u8]>::to_vec)
            .collect();
        if got.len() != frames {
            return Err(LeRobotError::Invalid(format!(
                "{}: expected {frames} frames from {start_s} s, decoded {}",
                path.display(),
                got.len()
            )));
        }
        Ok(got)
    }
}

fn drain(stderr: Option<std::process::ChildStderr>) -> Option<JoinHandle<String>> {
    stderr.map(|mut s| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = s.read_to_string(&mut text);
            text
        })
    })
}

/// An ffmpeg process encoding frames fed through its stdin.
#[derive(Debug)]
pub struct VideoEncoder {
    child: Child,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    tmp: PathBuf,
    path: PathBuf,
    frame_len: usize,
    frames: usize,
}

impl VideoEncoder {
    /// Feeds one RGB frame (`width * height * 3` bytes).
    pub fn push(&mut self, rgb: &[u8]) -> Result<()> {
        if rgb.len() != self.frame_len {
            return Err(LeRobotError::Invalid(format!(
                "{}: frame of {} bytes, expected {}",
                self.path.display(),
                rgb.len(),
                self.frame_len
            )));
        }
        let stdin = self
            .stdin
            .as_mut()
            .ok_or_else(|| LeRobotError::Ffmpeg("encoder closed".into()))?;
        if let Err(e) = stdin.write_all(rgb) {
            let why = self.stop();
            return Err(LeRobotError::Ffmpeg(format!(
                "encoding {}: {e}: {why}",
                self.path.display()
            )));
        }
        self.frames += 1;
        Ok(())
    }

    fn stop(&mut self) -> String {
        drop(self.stdin.take());
        let _ = self.child.wait();
        self.stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }

    /// Closes the stream, waits for ffmpeg and renames the file into place. A stream that was
    /// given no frame is an error, and its ffmpeg is killed: SVT-AV1 flushing an empty stream
    /// never returns (libsvtav1 1.4), and an empty video is no episode's video anyway.
    pub fn finish(mut self) -> Result<usize> {
        if self.frames == 0 {
            let _ = self.child.kill();
            self.stop();
            let _ = std::fs::remove_file(&self.tmp);
            return Err(LeRobotError::Invalid(format!(
                "{}: no frame was given to encode",
                self.path.display()
            )));
        }
        drop(self.stdin.take());
        let status = self.child.wait().map_err(io_err(&self.path))?;
        let err = self
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        if !status.success() {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(LeRobotError::Ffmpeg(format!(
                "encoding {}: {}",
                self.path.display(),
                err.trim()
            )));
        }
        crate::fsx::commit(&self.tmp, &self.path)?;
        Ok(self.frames)
    }
}

impl Drop for VideoEncoder {
    fn drop(&mut self) {
        if self.stdin.is_some() {
            let _ = self.child.kill();
            self.stop();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[ignore = "needs ffmpeg with libsvtav1 (.ci/run installs it)"]
    fn an_encoder_given_no_frame_fails_at_once_instead_of_hanging() {
        let Some(()) = codegraph_test_support::ffmpeg_av1() else {
            return;
        };
        let dir = codegraph_test_support::TempDir::new("empty-video");
        let path = dir.join("empty.mp4");
        let encoder = Ffmpeg::detect()
            .unwrap()
            .encoder(&path, 64, 48, 10)
            .unwrap();
        let err = encoder.finish().unwrap_err();
        assert!(err.to_string().contains("no frame"), "{err}");
        assert!(!path.exists());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no temporary file left"
        );
    }
}
