//! The camera: a fixed view of the room rendering the skeleton as a stick figure, H.264 in
//! an MP4 with an AAC track of what its microphone heard — on the camera's own clock.
//!
//! Frame `k` shows the body at session time `clock.session(k / FPS)` (media time 0 is the
//! first frame); audio sample `k` likewise at `clock.session(k / 16 kHz)`. Encoding is
//! deterministic (single-threaded x264, no timestamps of the wall clock), so the same seed
//! gives the same bytes.

use crate::audio::{AUDIO_RATE, SoundScene};
use crate::body::forward_kinematics;
use crate::imu::Clock;
use crate::math::Vec3;
use crate::session::SimulatedSession;
use crate::{Error, Result};
use ffmpeg_next as ff;
use narrated_dataset::rng::SplitMix64;
use std::path::Path;

/// Frame rate, Hz.
pub const FPS: f64 = 25.0;
/// Frame width, pixels.
pub const WIDTH: u32 = 320;
/// Frame height, pixels.
pub const HEIGHT: u32 = 240;

/// A pinhole camera in a corner of the room.
struct Camera {
    eye: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    focal: f64,
}

impl Camera {
    fn new() -> Self {
        let eye = Vec3::new(4.8, -3.6, 2.4);
        let target = Vec3::new(0.2, 0.4, 0.5);
        let f = target - eye;
        let forward = f * (1.0 / f.norm());
        let r = forward.cross(Vec3::new(0.0, 0.0, 1.0));
        let right = r * (1.0 / r.norm());
        let up = right.cross(forward);
        Self {
            eye,
            forward,
            right,
            up,
            focal: 190.0,
        }
    }

    fn project(&self, p: Vec3) -> Option<(f64, f64)> {
        let d = p - self.eye;
        let depth = d.dot(self.forward);
        (depth > 0.1).then(|| {
            (
                f64::from(WIDTH) / 2.0 + self.focal * d.dot(self.right) / depth,
                f64::from(HEIGHT) / 2.0 - self.focal * d.dot(self.up) / depth,
            )
        })
    }
}

/// A grey-level frame being drawn.
struct Canvas {
    y: Vec<u8>,
}

impl Canvas {
    fn new(background: &[u8]) -> Self {
        Self {
            y: background.to_vec(),
        }
    }

    fn dot(&mut self, x: i64, y: i64, v: u8) {
        if (0..i64::from(WIDTH)).contains(&x) && (0..i64::from(HEIGHT)).contains(&y) {
            self.y[(y * i64::from(WIDTH) + x) as usize] = v;
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), v: u8, thick: i64) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (
                (a.0 + (b.0 - a.0) * t).round() as i64,
                (a.1 + (b.1 - a.1) * t).round() as i64,
            );
            for dx in 0..thick {
                for dy in 0..thick {
                    self.dot(x + dx, y + dy, v);
                }
            }
        }
    }
}

fn background(cam: &Camera) -> Vec<u8> {
    let mut c = Canvas {
        y: vec![40; (WIDTH * HEIGHT) as usize],
    };
    // Floor grid, 1 m.
    for i in -4..=5 {
        let f = f64::from(i);
        if let (Some(a), Some(b)) = (
            cam.project(Vec3::new(f, -4.0, 0.0)),
            cam.project(Vec3::new(f, 4.0, 0.0)),
        ) {
            c.line(a, b, 70, 1);
        }
        if let (Some(a), Some(b)) = (
            cam.project(Vec3::new(-4.0, f, 0.0)),
            cam.project(Vec3::new(5.0, f, 0.0)),
        ) {
            c.line(a, b, 70, 1);
        }
    }
    c.y
}

fn draw_body(c: &mut Canvas, cam: &Camera, s: &SimulatedSession, t: f64) {
    let pose = s
        .script
        .pose_at(t, &s.participant.style(), &s.participant.body());
    let j = forward_kinematics(&pose, &s.participant.body()).joints;
    let mut bone = |a: Vec3, b: Vec3| {
        if let (Some(p), Some(q)) = (cam.project(a), cam.project(b)) {
            c.line(p, q, 235, 2);
        }
    };
    bone(j.pelvis, j.neck);
    bone(j.neck, j.head);
    for s in 0..2 {
        bone(j.neck, j.shoulder[s]);
        bone(j.shoulder[s], j.elbow[s]);
        bone(j.elbow[s], j.wrist[s]);
        bone(j.wrist[s], j.hand[s]);
        bone(j.pelvis, j.hip[s]);
        bone(j.hip[s], j.knee[s]);
        bone(j.knee[s], j.ankle[s]);
        bone(j.ankle[s], j.toe[s]);
    }
    if let Some((x, y)) = cam.project(j.head) {
        for a in 0..24 {
            let ang = f64::from(a) / 24.0 * std::f64::consts::TAU;
            c.dot(
                (x + 5.0 * ang.cos()).round() as i64,
                (y + 5.0 * ang.sin()).round() as i64,
                235,
            );
        }
    }
}

fn ff_err(path: &Path) -> impl Fn(ff::Error) -> Error + '_ {
    move |e| Error::Output {
        path: path.to_owned(),
        message: format!("ffmpeg: {e}"),
    }
}

/// Renders and encodes the session video (and, with `scene`, its audio track).
#[allow(clippy::too_many_lines)] // set-up, then one loop that interleaves the two streams
pub fn write(
    path: &Path,
    s: &SimulatedSession,
    clock: &Clock,
    scene: Option<&SoundScene>,
    rng: &mut SplitMix64,
) -> Result<()> {
    let err = ff_err(path);
    ff::init().map_err(&err)?;
    ff::util::log::set_level(ff::util::log::Level::Error);
    let mut octx = ff::format::output(&path).map_err(&err)?;
    let global_header = octx
        .format()
        .flags()
        .contains(ff::format::Flags::GLOBAL_HEADER);

    let h264 = ff::encoder::find(ff::codec::Id::H264).ok_or_else(|| Error::Tool {
        tool: "ffmpeg",
        message: "no H.264 encoder (libx264) in this libavcodec".into(),
    })?;
    let mut vstream = octx.add_stream(h264).map_err(&err)?;
    let mut venc = ff::codec::context::Context::new_with_codec(h264)
        .encoder()
        .video()
        .map_err(&err)?;
    venc.set_width(WIDTH);
    venc.set_height(HEIGHT);
    venc.set_format(ff::format::Pixel::YUV420P);
    venc.set_time_base((1, FPS as i32));
    venc.set_frame_rate(Some((FPS as i32, 1)));
    if global_header {
        venc.set_flags(ff::codec::Flags::GLOBAL_HEADER);
    }
    let mut vopts = ff::Dictionary::new();
    vopts.set("preset", "ultrafast");
    vopts.set("crf", "30");
    vopts.set("threads", "1");
    let mut venc = venc.open_with(vopts).map_err(&err)?;
    vstream.set_parameters(&venc);
    vstream.set_time_base((1, FPS as i32));
    let v_index = vstream.index();

    let mut audio = None;
    if scene.is_some() {
        let aac = ff::encoder::find(ff::codec::Id::AAC).ok_or_else(|| Error::Tool {
            tool: "ffmpeg",
            message: "no AAC encoder".into(),
        })?;
        let mut astream = octx.add_stream(aac).map_err(&err)?;
        let mut aenc = ff::codec::context::Context::new_with_codec(aac)
            .encoder()
            .audio()
            .map_err(&err)?;
        aenc.set_rate(AUDIO_RATE as i32);
        aenc.set_channel_layout(ff::ChannelLayout::MONO);
        aenc.set_channels(1);
        aenc.set_format(ff::format::Sample::F32(ff::format::sample::Type::Planar));
        aenc.set_bit_rate(48_000);
        aenc.set_time_base((1, AUDIO_RATE as i32));
        if global_header {
            aenc.set_flags(ff::codec::Flags::GLOBAL_HEADER);
        }
        let aenc = aenc.open_with(ff::Dictionary::new()).map_err(&err)?;
        astream.set_parameters(&aenc);
        astream.set_time_base((1, AUDIO_RATE as i32));
        audio = Some((astream.index(), aenc));
    }
    octx.write_header().map_err(&err)?;
    let v_tb = octx
        .stream(v_index)
        .map_or(ff::Rational(1, FPS as i32), |st| st.time_base());

    let cam = Camera::new();
    let bg = background(&cam);
    let end_media = clock.device(s.script.duration + 1.0);
    let n_frames = (end_media * FPS).floor() as i64;
    let mut frame = ff::frame::Video::new(ff::format::Pixel::YUV420P, WIDTH, HEIGHT);
    let mut packet = ff::Packet::empty();

    let mut audio_pos: i64 = 0;
    let n_audio = (end_media * f64::from(AUDIO_RATE)).floor() as i64;
    let mut arng = rng.fork(1);
    for k in 0..n_frames {
        let t = clock.session(k as f64 / FPS);
        let mut canvas = Canvas::new(&bg);
        if t >= 0.0 {
            draw_body(&mut canvas, &cam, s, t.min(s.script.duration));
        }
        let stride = frame.stride(0);
        {
            let ydata = frame.data_mut(0);
            for row in 0..HEIGHT as usize {
                ydata[row * stride..row * stride + WIDTH as usize]
                    .copy_from_slice(&canvas.y[row * WIDTH as usize..(row + 1) * WIDTH as usize]);
            }
        }
        for plane in 1..3 {
            frame.data_mut(plane).fill(128);
        }
        frame.set_pts(Some(k));
        venc.send_frame(&frame).map_err(&err)?;
        drain(
            &mut venc,
            &mut packet,
            v_index,
            (1, FPS as i32).into(),
            v_tb,
            &mut octx,
            &err,
        )?;

        // Keep the audio up to the video's time.
        if let (Some((a_index, aenc)), Some(scene)) = (audio.as_mut(), scene) {
            let frame_size = i64::from(aenc.frame_size().max(1));
            let a_tb = ff::Rational(1, AUDIO_RATE as i32);
            let until = (((k + 1) as f64 / FPS) * f64::from(AUDIO_RATE)) as i64;
            while audio_pos + frame_size <= until.min(n_audio) {
                let mut af = ff::frame::Audio::new(
                    ff::format::Sample::F32(ff::format::sample::Type::Planar),
                    frame_size as usize,
                    ff::ChannelLayout::MONO,
                );
                af.set_rate(AUDIO_RATE);
                {
                    let plane = af.plane_mut::<f32>(0);
                    for (i, v) in plane.iter_mut().enumerate() {
                        let ts =
                            clock.session((audio_pos + i as i64) as f64 / f64::from(AUDIO_RATE));
                        *v = (scene.at(ts) + 0.004 * arng.normal() as f32).clamp(-1.0, 1.0);
                    }
                }
                af.set_pts(Some(audio_pos));
                audio_pos += frame_size;
                aenc.send_frame(&af).map_err(&err)?;
                let st_tb = octx.stream(*a_index).map_or(a_tb, |st| st.time_base());
                drain(aenc, &mut packet, *a_index, a_tb, st_tb, &mut octx, &err)?;
            }
        }
    }
    venc.send_eof().map_err(&err)?;
    drain(
        &mut venc,
        &mut packet,
        v_index,
        (1, FPS as i32).into(),
        v_tb,
        &mut octx,
        &err,
    )?;
    if let Some((a_index, aenc)) = audio.as_mut() {
        aenc.send_eof().map_err(&err)?;
        let a_tb = ff::Rational(1, AUDIO_RATE as i32);
        let st_tb = octx.stream(*a_index).map_or(a_tb, |st| st.time_base());
        drain(aenc, &mut packet, *a_index, a_tb, st_tb, &mut octx, &err)?;
    }
    octx.write_trailer().map_err(&err)?;
    Ok(())
}

/// Writes every packet the encoder has ready, rescaled to the stream's time base.
fn drain(
    enc: &mut ff::encoder::Encoder,
    packet: &mut ff::Packet,
    index: usize,
    enc_tb: ff::Rational,
    st_tb: ff::Rational,
    octx: &mut ff::format::context::Output,
    err: &impl Fn(ff::Error) -> Error,
) -> Result<()> {
    while enc.receive_packet(packet).is_ok() {
        packet.set_stream(index);
        packet.rescale_ts(enc_tb, st_tb);
        packet.write_interleaved(octx).map_err(err)?;
    }
    Ok(())
}
