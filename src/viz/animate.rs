//! Animations of frames (`covsim animate`): GIF through `image`'s gif
//! encoder, MP4 through `ffmpeg` when it is installed.

use std::path::{Path, PathBuf};

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, RgbaImage};

use crate::error::Error;

/// The container an animation is written in, from the file's extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Container {
    /// `.gif`.
    Gif,
    /// `.mp4` (needs `ffmpeg`).
    Mp4,
}

impl Container {
    /// The container of `path` (`.gif` or `.mp4`, any case).
    pub fn of(path: &Path) -> Result<Container, Error> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .as_deref()
        {
            Some("gif") => Ok(Container::Gif),
            Some("mp4") => Ok(Container::Mp4),
            _ => Err(Error::Argument {
                arg: "--out".into(),
                msg: format!("{}: write a .gif or an .mp4", path.display()),
            }),
        }
    }
}

/// `ffmpeg` on `PATH`, or the error that says it is missing (exit status 1).
pub fn find_ffmpeg() -> Result<PathBuf, Error> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .map(|d| d.join("ffmpeg"))
        .find(|p| p.is_file())
        .ok_or_else(|| {
            Error::Other(
                "ffmpeg not found on PATH: install it (apt-get install ffmpeg) to write .mp4, or write a .gif"
                    .into(),
            )
        })
}

/// Writes frames one at a time into a GIF or an MP4.
pub enum Animation {
    /// Frames encoded as they come.
    Gif(Box<GifEncoder<std::io::BufWriter<std::fs::File>>>, u32),
    /// Frames kept as PNGs in a temporary folder until [`Animation::finish`].
    Mp4 {
        /// The ffmpeg binary.
        ffmpeg: PathBuf,
        /// The temporary frames.
        frames: FramesDir,
        /// How many so far.
        count: usize,
        /// Frames per second.
        fps: f64,
        /// The output.
        out: PathBuf,
    },
}

impl Animation {
    /// Start an animation at `out` with `fps` frames per second.
    pub fn create(out: &Path, fps: f64) -> Result<Animation, Error> {
        if !(fps.is_finite() && fps > 0.0 && fps <= 100.0) {
            return Err(Error::Argument {
                arg: "--fps".into(),
                msg: format!("must lie in (0, 100], got {fps}"),
            });
        }
        let container = Container::of(out)?;
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        match container {
            Container::Gif => {
                let file = std::fs::File::create(out).map_err(|e| Error::io(out, e))?;
                let mut enc = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
                enc.set_repeat(Repeat::Infinite)
                    .map_err(|e| img_err(out, e))?;
                // GIF delays are in hundredths of a second.
                let cs = (100.0 / fps).round().max(1.0) as u32;
                Ok(Animation::Gif(Box::new(enc), cs))
            }
            Container::Mp4 => {
                let ffmpeg = find_ffmpeg()?;
                let frames = FramesDir::beside(out)?;
                Ok(Animation::Mp4 {
                    ffmpeg,
                    frames,
                    count: 0,
                    fps,
                    out: out.to_path_buf(),
                })
            }
        }
    }

    /// Append a frame.
    pub fn push(&mut self, img: RgbaImage, out: &Path) -> Result<(), Error> {
        match self {
            Animation::Gif(enc, cs) => enc
                .encode_frame(Frame::from_parts(
                    img,
                    0,
                    0,
                    Delay::from_numer_denom_ms(10 * *cs, 1),
                ))
                .map_err(|e| img_err(out, e)),
            Animation::Mp4 { frames, count, .. } => {
                let p = frames.path().join(format!("frame_{count:05}.png"));
                crate::viz::draw::save_rgba(&p, &img)?;
                *count += 1;
                Ok(())
            }
        }
    }

    /// Finish the file (for MP4: run ffmpeg over the frames).
    pub fn finish(self) -> Result<(), Error> {
        match self {
            Animation::Gif(enc, _) => {
                drop(enc);
                Ok(())
            }
            Animation::Mp4 {
                ffmpeg,
                frames,
                fps,
                out,
                ..
            } => {
                let status = std::process::Command::new(&ffmpeg)
                    .args(["-y", "-loglevel", "error", "-framerate"])
                    .arg(format!("{fps}"))
                    .arg("-i")
                    .arg(frames.path().join("frame_%05d.png"))
                    .args([
                        "-c:v",
                        "libx264",
                        "-pix_fmt",
                        "yuv420p",
                        "-vf",
                        "scale=trunc(iw/2)*2:trunc(ih/2)*2",
                    ])
                    .arg(&out)
                    .status()
                    .map_err(|e| Error::io(&ffmpeg, e))?;
                if !status.success() {
                    return Err(Error::Other(format!(
                        "{} failed ({status}) writing {}",
                        ffmpeg.display(),
                        out.display()
                    )));
                }
                Ok(())
            }
        }
    }
}

/// A folder of temporary frames beside the output, removed when dropped.
pub struct FramesDir(PathBuf);

impl FramesDir {
    fn beside(out: &Path) -> Result<FramesDir, Error> {
        let mut name = out.file_name().unwrap_or_default().to_os_string();
        name.push(format!(".frames-{}", std::process::id()));
        let dir = out.with_file_name(name);
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        Ok(FramesDir(dir))
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for FramesDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn img_err(path: &Path, e: image::ImageError) -> Error {
    match e {
        image::ImageError::IoError(io) => Error::io(path, io),
        other => Error::Other(format!("{}: {other}", path.display())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn containers() {
        assert_eq!(Container::of(Path::new("a/b.GIF")).unwrap(), Container::Gif);
        assert_eq!(Container::of(Path::new("b.mp4")).unwrap(), Container::Mp4);
        let e = Container::of(Path::new("b.avi")).unwrap_err();
        assert!(e.is_input() && e.to_string().contains(".gif"), "{e}");
    }
}
